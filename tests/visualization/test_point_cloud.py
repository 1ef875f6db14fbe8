"""The fused point cloud and its PLY file."""
import math

import numpy as np
import pytest
import torch

from projects.bevscope.visualization import (depth_to_points, read_ply,
                                             surround_point_cloud, write_ply)


def intrinsics(f, cx, cy):
    K = torch.eye(4)
    K[0, 0] = K[1, 1] = f
    K[0, 2], K[1, 2] = cx, cy
    return K


def yaw_pose(yaw_deg, t):
    """cam2ego of a camera looking along ``yaw`` (x forward, y left)."""
    yaw = math.radians(yaw_deg)
    z = torch.tensor([math.cos(yaw), math.sin(yaw), 0.])
    x = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.])
    y = torch.tensor([0., 0., -1.])
    mat = torch.eye(4)
    mat[:3, :3] = torch.stack([x, y, z], 1)
    mat[:3, 3] = torch.tensor(t)
    return mat


def test_pixels_land_where_their_rays_meet_the_depth():
    h, w = 5, 7
    K = intrinsics(10.0, 3.0, 2.0)
    cams = torch.stack(
        [yaw_pose(0, [1.5, 0., 1.6]),
         yaw_pose(90, [0., 0.8, 1.6])])
    depth = torch.full((2, h, w), 8.0)
    pts = depth_to_points(depth, K.expand(2, 4, 4), cams)
    assert pts.shape == (2, h, w, 3)
    # the principal point of the front camera: 8 m straight ahead
    assert torch.allclose(pts[0, 2, 3], torch.tensor([9.5, 0., 1.6]))
    # of the left-looking camera: 8 m to the left of its mount
    assert torch.allclose(
        pts[1, 2, 3], torch.tensor([0., 8.8, 1.6]), atol=1e-5)
    # one pixel to the right of it in the front camera: -y, by d / f
    assert torch.allclose(pts[0, 2, 4], torch.tensor([9.5, -0.8, 1.6]))
    # a row lower: down
    assert torch.allclose(pts[0, 3, 3], torch.tensor([9.5, 0., 0.8]))


def test_cloud_keeps_the_evaluation_range_only():
    depth = torch.tensor([[[0.05, 1.0, 50.0, 80.0, 120.0]]])
    imgs = torch.arange(15, dtype=torch.uint8).view(1, 1, 5, 3)
    cloud = surround_point_cloud(depth, imgs,
                                 intrinsics(2.0, 2.0, 0.0)[None],
                                 torch.eye(4)[None], (0.1, 80.0))
    assert cloud['valid'].tolist() == [[[False, True, True, False, False]]]
    assert cloud['xyz'].shape == (2, 3)
    assert cloud['rgb'].tolist() == [[3, 4, 5], [6, 7, 8]]
    assert torch.allclose(cloud['xyz'][:, 2], torch.tensor([1.0, 50.0]))


def test_ply_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(100, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (100, 3), dtype=np.uint8)
    path = tmp_path / 'cloud.ply'
    write_ply(str(path), xyz, rgb)
    header = path.read_bytes().split(b'end_header\n')[0].decode()
    assert 'element vertex 100' in header and 'property uchar red' in header
    xyz2, rgb2 = read_ply(str(path))
    assert np.array_equal(xyz, xyz2) and np.array_equal(rgb, rgb2)
    assert [p.name for p in tmp_path.iterdir()] == ['cloud.ply']
    with pytest.raises(ValueError, match='100 points but 99 colours'):
        write_ply(str(tmp_path / 'bad.ply'), xyz, rgb[:99])
    assert not (tmp_path / 'bad.ply').exists()
