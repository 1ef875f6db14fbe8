"""Properties of the multi-camera depth consistency loss."""
import math

import pytest
import torch

from projects.bevscope.models.geometry import pixel_grid
from projects.bevscope.models.losses import DepthConsistencyLoss
from projects.bevscope.models.losses.depth_consistency import ring_pairs

H, W = 24, 40
# camera x right, y down, z forward -> ego x forward, y left, z up
CAM_TO_EGO = torch.tensor([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])


def cam2ego(yaw_deg, position):
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    E = torch.eye(4)
    E[:3, :3] = torch.tensor([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ CAM_TO_EGO
    E[:3, 3] = torch.tensor(position)
    return E


def intrinsics():
    K = torch.eye(4)
    K[0, 0] = K[1, 1] = 0.8 * W
    K[0, 2], K[1, 2] = (W - 1) / 2, (H - 1) / 2
    return K


def wall_depth(K, E, x_wall=10.0):
    """(1, H, W) depth of the vertical plane x = x_wall (ego frame)."""
    rays = E[:3, :3] @ torch.linalg.inv(K[:3, :3]) @ pixel_grid(H, W, K)
    return ((x_wall - E[0, 3]) / rays[0]).reshape(1, H, W)


def scene(yaws, positions, b=2):
    K = intrinsics()
    E = torch.stack([cam2ego(y, p) for y, p in zip(yaws, positions)])
    depth = torch.stack([wall_depth(K, e) for e in E])
    return dict(
        depth=depth.expand(b, -1, -1, -1, -1).clone(),
        cam2img=K.expand(b, len(yaws), 4, 4).clone(),
        cam2ego=E.expand(b, -1, -1, -1).clone())


def test_consistent_scene_is_zero_and_scaled_depth_is_not():
    inputs = scene([20, -20], [[1.0, 0.3, 1.5], [1.0, -0.3, 1.5]])
    assert (inputs['depth'] > 0).all()
    loss = DepthConsistencyLoss(loss_weight=1.0)
    value, maps = loss(**inputs, return_map=True)
    assert maps['pairs'] == [(0, 1), (1, 0)]
    overlap = maps['valid'].float().mean(dim=(0, 2, 3, 4))
    assert (overlap > 0.2).all() and (overlap < 1).all()
    scaled = dict(inputs, depth=inputs['depth'].clone())
    scaled['depth'][:, 1] *= 1.1
    bad = loss(**scaled)
    assert value < 0.01 * bad
    assert bad > 0.3  # ~10 % of ~10 m
    assert torch.allclose(
        DepthConsistencyLoss()(**scaled), 1e-4 * bad, rtol=1e-5)


def test_gradients_reach_both_depths_and_autocast():
    inputs = scene([20, -20], [[1.0, 0.3, 1.5], [1.0, -0.3, 1.5]])
    depth = (inputs['depth'] *
             torch.tensor([1.0, 1.2]).reshape(1, 2, 1, 1, 1)).requires_grad_()
    loss = DepthConsistencyLoss()
    value = loss(depth, inputs['cam2img'], inputs['cam2ego'])
    value.backward()
    assert torch.isfinite(depth.grad).all()
    assert (depth.grad[:, 0].abs().sum()
            > 0) and (depth.grad[:, 1].abs().sum() > 0)
    with torch.autocast('cpu', dtype=torch.bfloat16):
        out = loss(depth.detach().bfloat16(), inputs['cam2img'],
                   inputs['cam2ego'])
    assert torch.isfinite(out) and torch.allclose(out, value, rtol=0.05)


def test_no_overlap_gives_zero_loss_and_zero_grad():
    # Back to back: camera 0's points are behind camera 1 and vice versa.
    inputs = scene([0, 180], [[1.0, 0, 1.5], [-1.0, 0, 1.5]])
    inputs['depth'][:, 1] = 5.0
    depth = inputs.pop('depth').requires_grad_()
    value = DepthConsistencyLoss()(depth, **inputs, pairs=[(0, 1)])
    value.backward()
    assert value == 0
    assert torch.isfinite(depth.grad).all() and (depth.grad == 0).all()


def test_single_camera_has_no_pairs():
    inputs = scene([0], [[1.0, 0, 1.5]])
    depth = inputs.pop('depth').requires_grad_()
    value = DepthConsistencyLoss()(depth, **inputs)
    value.backward()
    assert value == 0 and (depth.grad == 0).all()


def test_ring_pairs_of_nuscenes_rig():
    # nuScenes order: FRONT, FRONT_RIGHT, FRONT_LEFT, BACK, BACK_LEFT,
    # BACK_RIGHT; ring FRONT-FRONT_RIGHT-BACK_RIGHT-BACK-BACK_LEFT-FRONT_LEFT
    yaws = [0, -55, 55, 180, 110, -110]
    E = torch.stack([cam2ego(y, [0.0, 0, 1.5]) for y in yaws])
    assert ring_pairs(E) == [(0, 1), (0, 2), (1, 5), (2, 4), (3, 4), (3, 5)]
    assert ring_pairs(E[:2]) == [(0, 1)]


def test_bad_pairs_and_shapes_raise():
    inputs = scene([20, -20], [[1.0, 0.3, 1.5], [1.0, -0.3, 1.5]])
    with pytest.raises(ValueError, match='pair'):
        DepthConsistencyLoss(pairs=[(0, 2)])(**inputs)
    with pytest.raises(ValueError, match='cam2img'):
        DepthConsistencyLoss()(inputs['depth'], inputs['cam2img'][:, :1],
                               inputs['cam2ego'])
