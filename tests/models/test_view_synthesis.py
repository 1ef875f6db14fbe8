"""Tests of the view-synthesis functions the detector composes."""
import math

import pytest
import torch

from projects.bevscope.models import view_synthesis as vs
from projects.bevscope.models.geometry import inverse, pose_vec_to_mat
from projects.bevscope.models.losses import SmoothnessLoss

F64 = dict(dtype=torch.float64)


def intrinsics(fx, n=3, h=32, w=48):
    """(1, n, 4, 4) cam2img with focal lengths ``fx`` (a list of n)."""
    K = torch.eye(4, **F64).repeat(1, n, 1, 1)
    K[0, :, 0, 0] = K[0, :, 1, 1] = torch.tensor(fx, **F64)
    K[0, :, 0, 2], K[0, :, 1, 2] = (w - 1) / 2, (h - 1) / 2
    return K


@pytest.mark.parametrize('focal_scale', [None, 40.0])
def test_depth_and_disparity_round_trip(focal_scale):
    """to_disp inverts to_depth over the depth range (float64)."""
    K = intrinsics([30.0, 45.0, 60.0])
    gen = torch.Generator().manual_seed(0)
    disp = torch.rand(1, 3, 1, 8, 8, generator=gen, **F64)
    depth = vs.to_depth(disp, K, 0.5, 40.0, focal_scale)
    back = vs.to_disp(depth, K, 0.5, 40.0, focal_scale)
    assert torch.allclose(back, disp, rtol=0, atol=1e-12)
    if focal_scale is not None:
        # the same disparity is a farther depth for a longer focal length
        plain = vs.to_depth(disp, K, 0.5, 40.0)
        ratio = depth / plain
        for i, fx in enumerate([30.0, 45.0, 60.0]):
            assert torch.allclose(ratio[0, i], torch.tensor(fx / 40.0, **F64))


@pytest.mark.parametrize('focal_scale', [None, 40.0])
def test_depth_cap_is_the_depth_of_the_sky(focal_scale):
    """Disparity 0 is every camera's cap, focal factor included."""
    K = intrinsics([30.0, 45.0, 60.0])
    sky = vs.to_depth(
        torch.zeros(1, 3, 1, 4, 4, **F64), K, 0.5, 40.0, focal_scale)
    cap = torch.as_tensor(vs.depth_cap(K, 40.0, focal_scale), **F64)
    cap = cap.expand(1, 3)[..., None, None, None]
    assert torch.allclose(sky, cap.expand_as(sky), rtol=1e-12, atol=0)


def rig(yaws):
    """cam2ego (N, 4, 4) of cameras looking along ``yaws`` (degrees)."""
    mats = []
    for yaw in map(math.radians, yaws):
        z = torch.tensor([math.cos(yaw), math.sin(yaw), 0.])
        x = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.])
        mat = torch.eye(4)
        mat[:3, :3] = torch.stack([x, torch.tensor([0., 0., -1.]), z], 1)
        mats.append(mat)
    return torch.stack(mats)


def test_ring_neighbours_are_the_nearest_yaws_on_either_side():
    yaws = [0, 180, -55, 110, 55, -110]  # a shuffled nuScenes-like rig
    nbrs = vs.ring_neighbours(rig(yaws))
    for i, yaw in enumerate(yaws):
        gaps = {(y - yaw) % 360: j for j, y in enumerate(yaws) if j != i}
        expected = {gaps[min(gaps)], gaps[max(gaps)]}
        assert set(nbrs[i]) == expected and len(nbrs[i]) == 2
    assert vs.ring_neighbours(rig([0])) == [[]]


def test_ego_motion_moves_a_static_point_between_the_frames():
    """The recorded poses' motion maps a world point seen at t = 0 to the
    same point seen from frame t (float64)."""
    cam2ego = rig([0, 90])[None, :, None].expand(1, 2, 2, 4, 4).double()
    ego2global = torch.stack([
        pose_vec_to_mat(torch.zeros(3), torch.zeros(3)),
        pose_vec_to_mat(
            torch.tensor([0., 0., 0.3]), torch.tensor([2., 1., 0.]))
    ]).double()[None, None].expand(1, 2, 2, 4, 4)
    inputs = dict(cam2ego=cam2ego, ego2global=ego2global)
    T = vs.ego_motion(inputs, 1)
    point = torch.tensor([7., -3., 1., 1.], **F64)
    for i in range(2):
        seen_0 = inverse(ego2global[0, i, 0] @ cam2ego[0, i, 0]) @ point
        seen_1 = inverse(ego2global[0, i, 1] @ cam2ego[0, i, 1]) @ point
        assert torch.allclose(T[0, i] @ seen_0, seen_1, atol=1e-12)


def test_smoothness_is_zero_for_a_flat_disparity_only():
    loss = SmoothnessLoss()
    gen = torch.Generator().manual_seed(0)
    raw = torch.rand(1, 2, 3, 32, 32, generator=gen)
    flat = [torch.full((1, 2, 1, 32 // 2**s, 32 // 2**s), 0.4) for s in (0, 1)]
    rough = [d + 0.1 * torch.rand(d.shape, generator=gen) for d in flat]
    assert vs.smoothness(loss, raw, flat) == 0
    assert vs.smoothness(loss, raw, rough) > 0


@pytest.mark.parametrize('kwargs, match', [
    (dict(sources=()), 'non-empty subset'),
    (dict(sources=('temporal', 'stereo')), 'non-empty subset'),
    (dict(motion_source='gps'), 'motion_source'),
    (dict(spatial_mode=None), 'set spatial_mode'),
    (dict(spatial_mode='max'), 'spatial_mode must be one of'),
    (dict(sources=('temporal', )), 'set spatial_mode=None'),
    (dict(spatial_weight=0.0), 'spatial_weight must be > 0'),
    (dict(focal_scale=-1.0), 'focal_scale must be > 0'),
])
def test_bad_options_are_refused(kwargs, match):
    options = dict(
        sources=('temporal', 'spatial'),
        motion_source='pose_net',
        spatial_mode='separate',
        spatial_weight=0.06,
        focal_scale=None)
    options.update(kwargs)
    with pytest.raises(ValueError, match=match):
        vs.check_options(**options)
