"""Tests of the pure depth-evaluation functions."""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from projects.bevscope.evaluation import (SurroundDepthMetric,
                                          compute_depth_errors)
from projects.bevscope.evaluation.functional import (depth_at_original,
                                                     lidar_abs_rel,
                                                     match_lidar, median_ratio,
                                                     pixels_to_input,
                                                     sample_depth)


def test_compute_depth_errors_hand_values():
    gt = np.array([1.0, 2.0, 4.0, 10.0])
    pred = np.array([1.1, 2.0, 5.0, 8.0])
    errors = compute_depth_errors(gt, pred)
    # d - p = -0.1, 0, -1, 2
    assert errors['abs_rel'] == pytest.approx((0.1 + 0 + 0.25 + 0.2) / 4)
    # standard Sq Rel, (d - p)^2 / d; the appendix's ((d - p) / d)^2
    # would give (0.01 + 0 + 0.0625 + 0.04) / 4 = 0.028125
    assert errors['sq_rel'] == pytest.approx((0.01 + 0 + 0.25 + 0.4) / 4)
    assert errors['rmse'] == pytest.approx(math.sqrt((0.01 + 1 + 4) / 4))
    logs = [math.log(1 / 1.1), 0, math.log(4 / 5), math.log(10 / 8)]
    assert errors['rmse_log'] == pytest.approx(
        math.sqrt(sum(x * x for x in logs) / 4))
    # max ratios 1.1, 1, 1.25, 1.25: the threshold is strict
    assert errors['a1'] == pytest.approx(0.5)
    assert errors['a2'] == pytest.approx(1.0)
    assert errors['a3'] == pytest.approx(1.0)


def test_compute_depth_errors_thresholds_between_powers():
    gt = np.ones(4)
    pred = np.array([1.2, 1.5, 1.9, 2.5])  # 1.25^2 = 1.5625, 1.25^3 = 1.95
    errors = compute_depth_errors(torch.tensor(gt), torch.tensor(pred))
    assert errors['a1'] == pytest.approx(0.25)
    assert errors['a2'] == pytest.approx(0.5)
    assert errors['a3'] == pytest.approx(0.75)


def test_compute_depth_errors_perfect():
    gt = np.array([0.5, 3.0, 70.0])
    errors = compute_depth_errors(gt, gt.copy())
    for name in ('abs_rel', 'sq_rel', 'rmse', 'rmse_log'):
        assert errors[name] == 0
    assert errors['a1'] == 1


@pytest.mark.parametrize('gt, pred', [
    (np.zeros(0), np.zeros(0)),
    (np.ones(3), np.ones(2)),
    (np.ones(2), np.array([1.0, 0.0])),
    (np.array([1.0, np.nan]), np.ones(2)),
])
def test_compute_depth_errors_rejects_bad_input(gt, pred):
    with pytest.raises(ValueError):
        compute_depth_errors(gt, pred)


def test_median_ratio():
    gt = np.array([1.0, 2.0, 30.0])
    assert median_ratio(gt, gt / 4) == pytest.approx(4.0)


def test_pixels_to_input_resize_and_crop():
    aug = torch.tensor([[0.5, 0, -3], [0, 0.25, -1], [0, 0, 1]])
    uv = torch.tensor([[10.0, 8.0], [0.0, 0.0]])
    out = pixels_to_input(uv, aug)
    assert torch.allclose(out, torch.tensor([[2.0, 1.0], [-3.0, -1.0]]))


def test_sample_depth_reads_bilinearly_at_pixel_centres():
    height, width = 4, 6
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float32),
        torch.arange(width, dtype=torch.float32),
        indexing='ij')
    ramp = 1 + u + 10 * v
    uv = torch.tensor([[0.0, 0.0], [5.0, 3.0], [2.5, 1.25], [-0.4, 0.0],
                       [-0.6, 0.0], [6.0, 1.0]])
    out = sample_depth(ramp, uv)
    assert torch.allclose(out['depth'][:3], torch.tensor([1.0, 36.0, 16.0]))
    assert out['inside'].tolist() == [True, True, True, True, False, False]


def test_sample_depth_equals_upsampling():
    """Reading at mapped pixels equals F.interpolate to full size."""
    torch.manual_seed(0)
    height, width, ori_h, ori_w = 5, 7, 15, 28
    depth = torch.rand(height, width) * 50 + 1
    sx, sy = width / ori_w, height / ori_h
    # pixel centre (u + 0.5) * s - 0.5: interpolate's align_corners=False
    aug = torch.tensor([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5],
                        [0, 0, 1]])
    up = F.interpolate(
        depth[None, None],
        size=(ori_h, ori_w),
        mode='bilinear',
        align_corners=False)[0, 0]
    v, u = torch.meshgrid(
        torch.arange(ori_h), torch.arange(ori_w), indexing='ij')
    uv = torch.stack([u.flatten(), v.flatten()], dim=1).float()
    out = sample_depth(depth, pixels_to_input(uv, aug))
    assert out['inside'].all()
    # two float32 formulations of the same bilinear samples: the sample
    # coordinates round ~1e-7 of a pixel apart, the depths to ~1e-6
    # relative: rtol 1e-5 (allclose's) with atol 1e-5
    assert torch.allclose(out['depth'], up.flatten(), atol=1e-5)


def test_depth_at_original_upsamples_and_blanks_the_crop():
    """A resize is F.interpolate; pixels cropped out of the input are 0."""
    torch.manual_seed(0)
    height, width, ori_h, ori_w = 5, 7, 15, 28
    depth = torch.rand(height, width) * 50 + 1
    sx, sy = width / ori_w, height / ori_h
    aug = np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5],
                    [0, 0, 1]])
    up = F.interpolate(
        depth[None, None],
        size=(ori_h, ori_w),
        mode='bilinear',
        align_corners=False)[0, 0]
    out = depth_at_original(depth, aug, (ori_h, ori_w))
    assert out.shape == (ori_h, ori_w)
    assert torch.allclose(out, up, atol=1e-5)
    # no resize, a crop of 3 columns from the left: those columns have no
    # depth, the rest is the input shifted
    crop = np.array([[1.0, 0, -3], [0, 1.0, 0], [0, 0, 1]])
    out = depth_at_original(depth, crop, (height, width + 3))
    assert (out[:, :3] == 0).all()
    assert torch.allclose(out[:, 3:], depth, atol=1e-5)


def test_lidar_matching_and_per_point_errors_by_hand():
    """The metric's LiDAR matching, once: range, crop, median scaling.

    A 2x resize (original pixel u -> 2u + 0.5) of a prediction that is 10 m
    on the left half and 20 m on the right; GT at 5, 20, 10 m on the
    image, one at 100 m (out of range) and one the crop removed.
    """
    depth = torch.full((4, 6), 10.0)
    depth[:, 3:] = 20.0
    aug = torch.tensor([[2., 0., 0.5], [0., 2., 0.5], [0., 0., 1.]])
    # each GT point lands between four input pixels of one value
    gt = torch.tensor([[0., 0., 5.], [2., 0., 20.], [0., 1., 10.],
                       [1., 1., 100.], [5., 0., 10.]])
    match = match_lidar(depth, gt, aug, (0.1, 80.0))
    assert match['num_in_range'] == 4
    assert match['gt'].tolist() == [5.0, 20.0, 10.0]  # u' = 10.5: cropped
    assert match['pred'].tolist() == [10.0, 20.0, 10.0]
    assert match['uv'].tolist() == [[0, 0], [2, 0], [0, 1]]
    assert match['uv_input'].tolist() == [[0.5, 0.5], [4.5, 0.5], [0.5, 2.5]]
    # median(gt) 10 / median(pred) 10: unscaled
    errors = lidar_abs_rel(depth, gt.numpy(), aug.numpy(), (0.1, 80.0))
    assert errors['abs_rel'] == pytest.approx([1.0, 0.0, 0.0])
    # the metric's Abs Rel of the image is their mean
    metric = SurroundDepthMetric()
    metric.process(None, [
        dict(
            token='t',
            cam_names=['CAM'],
            img_aug_matrix=aug[None].numpy(),
            pred_depth=dict(depth=depth[None]),
            gt_depth=[gt.numpy()])
    ])
    image = metric.results[0]['cams']['CAM']['lidar']
    assert image['num_in_range'] == 4 and image['num_used'] == 3
    assert image['full']['median']['abs_rel'] == pytest.approx(1 / 3)
