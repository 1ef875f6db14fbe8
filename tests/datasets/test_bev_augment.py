"""SurroundBEVRotate: the BEV frame turns, the world and the images do not.

A box centre (and a box corner, and the velocity's end point) projects into
the same pixel before and after the turn, through the sample's own
``lidar2img``; ``lidar2ego`` places it at the same spot of the ego frame;
the turn is the angle it reports, and the yaw turns with it.
"""
import math

import numpy as np
import pytest
import torch
from mmdet3d.structures import LiDARInstance3DBoxes

from projects.bevscope.datasets.transforms import SurroundBEVRotate
from projects.bevscope.datasets.transforms.bev_augment import z_turn


def _sample(rng):
    lidar2ego = np.eye(4)
    lidar2ego[:3, :3] = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]])  # 90 deg
    lidar2ego[:3, 3] = [0.9, 0.0, 1.8]
    lidar2img = np.stack([np.eye(4) for _ in range(2)])
    lidar2img[:, :3, :3] = rng.normal(size=(2, 3, 3))
    lidar2img[:, :3, 3] = rng.normal(size=(2, 3))
    boxes = torch.tensor([[10.0, -4.0, 0.5, 4.2, 1.9, 1.6, 0.4, 3.0, -1.0],
                          [-20.0, 7.0, 0.2, 0.6, 0.6, 1.7, -2.0, 0.0, 0.5]])
    return dict(
        token='t',
        lidar2img=lidar2img.astype(np.float32),
        lidar2ego=lidar2ego.astype(np.float32),
        gt_bboxes_3d=LiDARInstance3DBoxes(boxes, box_dim=9))


def _homogeneous(xyz):
    return np.concatenate([xyz, np.ones((len(xyz), 1))], 1)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_turn_keeps_every_projection_and_ego_position(seed):
    rng = np.random.default_rng(seed)
    before = _sample(rng)
    boxes = before['gt_bboxes_3d']
    centres = boxes.gravity_center.numpy().astype(np.float64)
    corners = boxes.corners.numpy().reshape(-1, 3).astype(np.float64)
    tips = centres.copy()
    tips[:, :2] += boxes.tensor[:, 7:9].numpy()  # where 1 s of motion ends
    np.random.seed(seed)
    after = SurroundBEVRotate()(dict(before, gt_bboxes_3d=boxes.clone()))
    angle = after['bev_rotation']
    assert -math.pi <= angle <= math.pi and abs(angle) > 1e-3
    new = after['gt_bboxes_3d']
    turn = z_turn(angle)
    for old_pts, new_pts in ((centres, new.gravity_center.numpy()),
                             (corners, new.corners.numpy().reshape(-1, 3)),
                             (tips,
                              np.concatenate([
                                  new.gravity_center.numpy()[:, :2] +
                                  new.tensor[:, 7:9].numpy(),
                                  new.gravity_center.numpy()[:, 2:]
                              ], 1))):
        # the new coordinates are the old ones turned ...
        np.testing.assert_allclose(
            new_pts, (_homogeneous(old_pts) @ turn.T)[:, :3], atol=1e-4)
        # ... and every projection and ego position stays where it was
        for key in ('lidar2img', 'lidar2ego'):
            a = np.asarray(before[key], np.float64)
            b = np.asarray(after[key], np.float64)
            old = _homogeneous(old_pts) @ np.swapaxes(a, -1, -2)
            got = _homogeneous(new_pts) @ np.swapaxes(b, -1, -2)
            np.testing.assert_allclose(got, old, rtol=1e-5, atol=1e-4)
    yaw = new.tensor[:, 6] - boxes.tensor[:, 6]
    np.testing.assert_allclose(yaw.numpy(), angle, atol=1e-6)
    # the input's boxes are not modified in place
    assert torch.equal(boxes.gravity_center,
                       torch.as_tensor(centres, dtype=torch.float32))


def test_range_and_swap_partner_are_refused():
    with pytest.raises(ValueError, match='rot_range'):
        SurroundBEVRotate(rot_range=(1.0, -1.0))
    sample = _sample(np.random.default_rng(0))
    sample['swap_lidar2img'] = sample['lidar2img']
    with pytest.raises(ValueError, match='swap_bev partner'):
        SurroundBEVRotate()(sample)


def test_detection_recipe_turns_after_loading_and_before_filtering():
    from pathlib import Path

    from projects.bevscope.utils import load_config
    cfg = load_config(
        str(
            Path(__file__).resolve().parents[2] / 'configs' /
            'bevscope_bevformer_det-only_synthetic_long.py'))
    types = [t['type'] for t in cfg.train_dataloader.dataset.pipeline]
    turn = types.index('SurroundBEVRotate')
    assert types.index('LoadSurroundFrames') < turn
    assert types.index('SurroundResizeCrop') < turn
    assert types.index('LoadAnnotations3D') < turn
    assert turn < types.index('ObjectRangeFilter') < types.index(
        'PackSurroundInputs')
    test = [t['type'] for t in cfg.test_dataloader.dataset.pipeline]
    assert 'SurroundBEVRotate' not in test
