"""Tests of SurroundDepthMetric (protocols, subsets, Evaluator path)."""
from typing import List, Optional
from unittest import mock

import numpy as np
import pytest
import torch
from mmdet3d.registry import METRICS
from mmdet3d.structures import Det3DDataSample
from mmengine.evaluator import Evaluator
from mmengine.structures import PixelData

from projects.bevscope.evaluation import SurroundDepthMetric

CAMS = ['CAM_FRONT', 'CAM_BACK']
H, W = 6, 8
PRINT_LOG = 'projects.bevscope.evaluation.depth_metric.print_log'


def make_sample(pred: np.ndarray,
                gt: List[np.ndarray],
                aug: Optional[np.ndarray] = None,
                cams: Optional[List[str]] = None,
                speeds: Optional[List[float]] = None,
                boxes: Optional[List[np.ndarray]] = None,
                token: str = 'tok') -> Det3DDataSample:
    """A data sample as the model's predict() leaves it."""
    cams = cams or CAMS[:len(gt)]
    if aug is None:
        aug = np.tile(np.eye(3, dtype=np.float32), (len(cams), 1, 1))
    metainfo = dict(
        cam_names=cams,
        img_aug_matrix=aug,
        token=token,
        img_shape=pred.shape[-2:])
    if speeds is not None:
        metainfo['object_speeds'] = np.asarray(speeds, dtype=np.float32)
    sample = Det3DDataSample(metainfo=metainfo)
    sample.pred_depth = PixelData(depth=torch.as_tensor(pred).float())
    sample.gt_depth = [np.asarray(g, dtype=np.float32) for g in gt]
    if boxes is not None:
        sample.gt_depth_boxes = [
            np.asarray(b, dtype=np.float32).reshape(-1, 5) for b in boxes
        ]
    return sample


def points(uv, depth) -> np.ndarray:
    """(M, 3) GT array from pixel list and depth(s)."""
    uv = np.asarray(uv, dtype=np.float32).reshape(-1, 2)
    depth = np.broadcast_to(np.asarray(depth, dtype=np.float32), len(uv))
    return np.concatenate([uv, depth[:, None]], axis=1)


def grid_points(step: int = 2) -> np.ndarray:
    """Pixel centres on a regular grid over an H x W image, (M, 2)."""
    v, u = np.meshgrid(
        np.arange(0, H, step), np.arange(0, W, step), indexing='ij')
    return np.stack([u.ravel(), v.ravel()], axis=1)


def evaluate(samples, **kwargs) -> dict:
    metric = SurroundDepthMetric(**kwargs)
    evaluator = Evaluator(metric)
    evaluator.process(data_samples=samples)
    with mock.patch(PRINT_LOG):
        return evaluator.evaluate(len(samples))


def test_registered_with_prefix():
    metric = METRICS.build(dict(type='SurroundDepthMetric'))
    assert isinstance(metric, SurroundDepthMetric)
    assert metric.prefix == 'depth'


def test_perfect_prediction():
    uv = grid_points()
    depth = 1 + np.arange(len(uv), dtype=np.float32)
    pred = np.zeros((2, H, W), dtype=np.float32)
    for cam in range(2):
        pred[cam, uv[:, 1], uv[:, 0]] = depth * (cam + 1)
        pred[cam][pred[cam] == 0] = 1
    gt = [points(uv, depth), points(uv, depth * 2)]
    res = evaluate([make_sample(pred, gt)])
    for key in ('depth/abs_rel', 'depth/scale_aware/abs_rel',
                'depth/CAM_FRONT/rmse', 'depth/scale_aware/CAM_BACK/sq_rel'):
        assert res[key] == pytest.approx(0, abs=1e-6)
    assert res['depth/a1'] == 1 and res['depth/scale_aware/a3'] == 1
    assert not any(np.isnan(v) for v in res.values())


def test_median_scaling_per_image_vs_scale_aware():
    uv = grid_points()
    gt_depth = np.linspace(2, 25, len(uv)).astype(np.float32)
    pred = np.ones((2, H, W), dtype=np.float32)
    # camera 0 predicts 2x the GT, camera 1 3x: one ratio per image
    pred[0, uv[:, 1], uv[:, 0]] = 2 * gt_depth
    pred[1, uv[:, 1], uv[:, 0]] = 3 * gt_depth
    gt = [points(uv, gt_depth)] * 2
    res = evaluate([make_sample(pred, gt)])
    assert res['depth/abs_rel'] == pytest.approx(0, abs=1e-6)
    assert res['depth/a1'] == 1
    assert res['depth/scale_aware/CAM_FRONT/abs_rel'] == pytest.approx(1)
    assert res['depth/scale_aware/CAM_BACK/abs_rel'] == pytest.approx(2)
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(1.5)
    assert res['depth/scale_aware/a3'] == 0


def test_clamp_after_scaling():
    uv = grid_points()
    pred = np.full((1, H, W), 100.0, dtype=np.float32)
    res = evaluate([make_sample(pred, [points(uv, 40.0)])])
    # scale-aware 100 m is clamped to 80 m
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(1.0)
    # median scaling takes 100 m to 40 m: no error
    assert res['depth/abs_rel'] == pytest.approx(0, abs=1e-6)
    # Half the pixels predict 100 m, half 50 m, GT 40 m. Scaled by
    # 40 / 75 first, they become 53.3 and 26.7 m (in range): Abs Rel 1/3.
    # Clamping first (80, 50 -> ratio 40 / 65) would give 0.23.
    half = np.where(np.arange(len(uv)) % 2 == 0, 100.0, 50.0)
    pred = np.ones((1, H, W), dtype=np.float32)
    pred[0, uv[:, 1], uv[:, 0]] = half
    res = evaluate([make_sample(pred, [points(uv, 40.0)])])
    assert res['depth/abs_rel'] == pytest.approx(1 / 3, abs=1e-4)
    # A scaled value above the range is clamped to it: GT 40 / 60 m,
    # prediction 10 / 240 m: ratio 50 / 125 = 0.4, scaled 4 and 96 -> 80 m;
    # Abs Rel (36 / 40 + 20 / 60) / 2 (unclamped it would be 0.75).
    depth = np.where(np.arange(len(uv)) % 2 == 0, 40.0, 60.0)
    pred[0, uv[:, 1], uv[:, 0]] = np.where(depth == 40.0, 10.0, 240.0)
    res = evaluate([make_sample(pred, [points(uv, depth)])])
    assert res['depth/abs_rel'] == pytest.approx((0.9 + 1 / 3) / 2, abs=1e-4)


def test_img_aug_matrix_half_resolution_ramp():
    """Prediction at half resolution (+ crop) read at the right pixels."""
    ori_h, ori_w = 2 * H + 4, 2 * W + 6
    v, u = np.meshgrid(np.arange(H), np.arange(W), indexing='ij')
    ramp = (5 + u + 3 * v).astype(np.float32)  # linear: bilinear is exact
    # original (u, v) -> input (u / 2 - 3, v / 2 - 2): resize, then crop
    aug = np.array([[[0.5, 0, -3], [0, 0.5, -2], [0, 0, 1]]], np.float32)
    uo, vo = np.meshgrid(
        np.arange(0, ori_w, 1.5), np.arange(0, ori_h, 1.5), indexing='xy')
    ui, vi = uo / 2 - 3, vo / 2 - 2
    on_input = (ui >= 0) & (ui <= W - 1) & (vi >= 0) & (vi <= H - 1)
    gt_in = points(
        np.stack([uo[on_input], vo[on_input]], 1),
        5 + ui[on_input] + 3 * vi[on_input])
    off = (ui < -0.5) | (vi < -0.5) | (ui > W - 0.5) | (vi > H - 0.5)
    # points cropped away carry a depth the prediction cannot match
    gt_off = points(np.stack([uo[off], vo[off]], 1), 70.0)
    assert len(gt_in) > 10 and len(gt_off) > 10
    gt = [np.concatenate([gt_in, gt_off])]
    res = evaluate([make_sample(ramp[None], gt, aug=aug)])
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(0, abs=1e-5)
    # the same GT read without the matrix lands on the wrong pixels
    wrong = evaluate([make_sample(ramp[None], [gt_in])])
    assert wrong['depth/scale_aware/abs_rel'] > 0.1


def test_gt_outside_eval_range_ignored():
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    gt = np.concatenate([
        points([[0, 0], [1, 1], [2, 2]], 10.0),
        points([[3, 3], [4, 4], [5, 5], [6, 5], [7, 5]],
               [0.0, 0.05, 0.1, 80.0, 100.0]),
    ])
    res = evaluate([make_sample(pred, [gt])])
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(0, abs=1e-6)
    # a narrower range drops the 10 m points too: nothing left
    with pytest.raises(ValueError, match='no GT depth point'):
        evaluate([make_sample(pred, [gt])], eval_max_depth=5.0)


def test_all_is_mean_of_camera_means():
    pred = np.full((2, H, W), 10.0, dtype=np.float32)
    uv = grid_points(1)
    samples = [
        # CAM_FRONT abs_rel 2 / 8 = 0.25 over 48 points; CAM_BACK 1.0, 2 pts
        make_sample(pred,
                    [points(uv, 8.0), points(uv[:2], 5.0)]),
        # CAM_FRONT abs_rel 0.5 on one point; CAM_BACK has no GT in range
        # and is left out of its camera's mean
        make_sample(
            pred,
            [points(uv[:1], 20.0), points(uv[:3], 90.0)]),
    ]
    res = evaluate(samples)
    front, back = (0.25 + 0.5) / 2, 1.0
    assert res['depth/scale_aware/CAM_FRONT/abs_rel'] == pytest.approx(front)
    assert res['depth/scale_aware/CAM_BACK/abs_rel'] == pytest.approx(back)
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(
        (front + back) / 2)
    assert res['depth/abs_rel'] == pytest.approx(0, abs=1e-6)


def dynamic_samples():
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    uv = grid_points()
    return [
        # two objects above 10 m/s: dynamic; abs_rel 0.25
        make_sample(pred, [points(uv, 8.0)], speeds=[12, 15, 0], token='a'),
        # one fast object only: not dynamic; abs_rel 1.0
        make_sample(pred, [points(uv, 5.0)], speeds=[12, 3], token='b'),
        # no objects, and no speeds at all: not dynamic
        make_sample(pred, [points(uv, 5.0)], speeds=[], token='c'),
        make_sample(pred, [points(uv, 5.0)], token='d'),
    ]


def test_dynamic_subset():
    res = evaluate(dynamic_samples())
    assert res['depth/scale_aware/dynamic/abs_rel'] == pytest.approx(0.25)
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(
        (0.25 + 3 * 1.0) / 4)
    assert 'depth/dynamic/CAM_FRONT/abs_rel' not in res
    res = evaluate(dynamic_samples(), dynamic_min_objects=1)
    assert res['depth/scale_aware/dynamic/abs_rel'] == pytest.approx(
        (0.25 + 1.0) / 2)


def test_empty_dynamic_subset_is_absent_and_logged():
    metric = SurroundDepthMetric(dynamic_speed_thr=20.0)
    metric.process(None, dynamic_samples())
    with mock.patch(PRINT_LOG) as log:
        res = metric.compute_metrics(metric.results)
    assert 'abs_rel' in res
    assert not any(
        key.startswith(('dynamic/', 'scale_aware/dynamic/')) for key in res)
    assert any('dynamic subset empty' in str(call) for call in log.mock_calls)


def test_moving_object_boxes():
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    uv = grid_points(1)
    in_box = (uv[:, 0] >= 2) & (uv[:, 0] <= 4) & (uv[:, 1] <= 2)
    in_slow = (uv[:, 0] >= 6) & (uv[:, 1] >= 4)
    depth = np.where(in_box, 5.0, 10.0)
    boxes = [[2, 0, 4, 2, 8.0], [6, 4, 7, 5, 0.5]]  # moving, parked
    sample = make_sample(pred, [points(uv, depth)], boxes=[boxes])
    res = evaluate([sample])
    assert in_box.sum() == 9 and in_slow.sum() == 4
    assert res['depth/scale_aware/moving_objects/abs_rel'] == pytest.approx(1)
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(9 / len(uv))
    # median scaling uses the whole image's ratio (1 here)
    assert res['depth/moving_objects/abs_rel'] == pytest.approx(1)
    res = evaluate([sample], moving_speed_thr=10.0)
    assert not any('moving_objects' in key for key in res)


def test_empty_evaluation_raises():
    with pytest.raises(ValueError, match='no samples'):
        SurroundDepthMetric().compute_metrics([])
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    far = make_sample(pred, [points(grid_points(), 90.0)])
    with pytest.raises(ValueError, match='no GT depth point'):
        evaluate([far])
    with pytest.raises(ValueError, match='no GT depth point'):
        evaluate([make_sample(pred, [np.zeros((0, 3))])])


def test_bad_input_names_the_sample():
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    gt = [points(grid_points(), 5.0)]
    metric = SurroundDepthMetric()
    with pytest.raises(ValueError, match='tok_x.*cameras'):
        metric.process(None, [make_sample(pred, gt * 2, token='tok_x')])
    pred[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match='tok_y CAM_FRONT.*non-finite'):
        metric.process(None, [make_sample(pred, gt, token='tok_y')])
    sample = make_sample(pred, gt, token='tok_z').to_dict()
    del sample['gt_depth']
    with pytest.raises(KeyError, match='tok_z.*gt_depth'):
        metric.process(None, [sample])


def test_evaluator_with_data_samples_and_table():
    pred = np.full((2, H, W), 10.0, dtype=np.float32)
    uv = grid_points()
    samples = [make_sample(pred, [points(uv, 8.0), points(uv, 10.0)])]
    metric = SurroundDepthMetric()
    evaluator = Evaluator([metric])
    evaluator.process(data_samples=samples, data_batch=None)
    with mock.patch(PRINT_LOG) as log:
        res = evaluator.evaluate(1)
    assert res['depth/scale_aware/CAM_FRONT/abs_rel'] == pytest.approx(0.25)
    assert res['depth/scale_aware/CAM_BACK/abs_rel'] == pytest.approx(0)
    assert all(isinstance(v, float) for v in res.values())
    tables = [str(c.args[0]) for c in log.mock_calls if c.args]
    table = next(t for t in tables if 'scale-aware' in t and 'full' in t)
    for word in ('CAM_FRONT', 'CAM_BACK', 'all', 'Abs Rel', 'RMSE log',
                 '0.250', '0.125'):
        assert word in table
    # Det3DDataSample objects passed to the metric directly work too
    metric.process(None, samples)
    with mock.patch(PRINT_LOG):
        direct = metric.compute_metrics(metric.results)
    assert direct['scale_aware/abs_rel'] == pytest.approx(0.125)


@pytest.mark.skipif(not torch.cuda.is_available(), reason='needs CUDA')
def test_prediction_on_gpu_matches_cpu():
    rng = np.random.default_rng(0)
    pred = rng.uniform(2, 30, (2, H, W)).astype(np.float32)
    uv = grid_points(1) + 0.3
    gt = [points(uv, rng.uniform(2, 30, len(uv))) for _ in range(2)]
    cpu = evaluate([make_sample(pred, gt)])
    sample = make_sample(pred, gt)
    sample.pred_depth = sample.pred_depth.to('cuda')
    gpu = evaluate([sample])
    assert gpu.keys() == cpu.keys()
    for key, value in cpu.items():
        assert gpu[key] == pytest.approx(value, rel=1e-5)


def dense_sample(pred: np.ndarray, dense: np.ndarray,
                 **kwargs) -> Det3DDataSample:
    """A data sample with dense GT (and an empty LiDAR GT)."""
    sample = make_sample(pred, [np.zeros((0, 3))] * len(pred), **kwargs)
    sample.gt_dense_depth = dense.astype(np.float32)
    return sample


def test_dense_gt_scores_every_pixel_in_range():
    rng = np.random.default_rng(1)
    gt = rng.uniform(2, 35, (2, H, W)).astype(np.float32)
    gt[0, 0, :4] = 0.0  # sky: no GT
    gt[1, 1, :2] = 90.0  # beyond eval_max_depth
    pred = gt * np.array([2.0, 1.0])[:, None, None]
    pred[0, 0, :4] = 5.0  # whatever the prediction in the sky
    pred[1, 1, :2] = 1.0
    res = evaluate([dense_sample(pred, gt)], gt='dense')
    assert res['depth/dense/abs_rel'] == pytest.approx(0, abs=1e-6)
    assert res['depth/scale_aware/dense/CAM_FRONT/abs_rel'] == pytest.approx(
        1.0, abs=1e-6)
    assert res['depth/scale_aware/dense/CAM_BACK/abs_rel'] == pytest.approx(
        0, abs=1e-6)
    assert not any(key.startswith('depth/abs_rel') for key in res)
    # One wrong pixel of known error: abs_rel = its share
    pred = gt.copy()
    pred[1, 3, 3] = 2 * gt[1, 3, 3]
    res = evaluate([dense_sample(pred, gt)], gt='dense')
    in_range = np.sum((gt[1] > 0.1) & (gt[1] < 80))
    assert res['depth/scale_aware/dense/CAM_BACK/abs_rel'] == pytest.approx(
        1 / in_range, rel=1e-5)


def test_dense_and_lidar_side_by_side():
    uv = grid_points()
    gt = np.full((1, H, W), 10.0, dtype=np.float32)
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    # The LiDAR GT says 8 m at its points, the dense GT 10 m everywhere.
    sample = make_sample(pred, [points(uv, 8.0)])
    sample.gt_dense_depth = gt
    res = evaluate([sample], gt=('lidar', 'dense'))
    assert res['depth/scale_aware/abs_rel'] == pytest.approx(0.25)
    assert res['depth/scale_aware/dense/abs_rel'] == pytest.approx(0)
    with pytest.raises(ValueError, match='gt must be one or more'):
        SurroundDepthMetric(gt='radar')
    with pytest.raises(ValueError, match='gt must be one or more'):
        SurroundDepthMetric(gt=('dense', 'dense'))


def test_dense_moving_objects_through_the_aug_matrix():
    # Input = original at half size; the box is in original pixels.
    aug = np.array([[[0.5, 0, -0.25], [0, 0.5, -0.25], [0, 0, 1]]], np.float32)
    gt = np.full((1, H, W), 10.0, dtype=np.float32)
    pred = gt.copy()
    pred[0, :2, :3] = 20.0  # input pixels (0..2, 0..1)
    # original pixels of those: u = 2 u' + 0.5 in [0.5, 4.5], v in [0.5, 2.5]
    boxes = [[[0.0, 0.0, 5.0, 3.0, 12.0]]]
    res = evaluate([dense_sample(pred, gt, aug=aug, boxes=boxes)], gt='dense')
    assert res['depth/scale_aware/dense/moving_objects/abs_rel'] == \
        pytest.approx(1.0)
    assert res['depth/scale_aware/dense/abs_rel'] == pytest.approx(6 / 48)


def test_dense_gt_of_the_wrong_size_is_named():
    pred = np.full((1, H, W), 10.0, dtype=np.float32)
    sample = dense_sample(pred, np.ones((1, H + 1, W)), token='tok_d')
    with pytest.raises(ValueError, match='tok_d.*gt_dense_depth'):
        SurroundDepthMetric(gt='dense').process(None, [sample])
    sample = make_sample(pred, [points(grid_points(), 5.0)], token='tok_e')
    with pytest.raises(KeyError, match='tok_e.*gt_dense_depth'):
        SurroundDepthMetric(gt='dense').process(None, [sample])


def test_per_image_file_gives_each_image_its_ratio(tmp_path):
    """Camera 0 predicts 2x the GT, camera 1 3x (second sample: 0.5x);
    each row has its image's factor and errors. The prediction is read by
    bilinear sampling in float32 at the pixel centres: weights of 1 up to
    float32 rounding, so 1e-6 relative (a few float32 epsilons)."""
    import csv
    uv = grid_points()
    gt_depth = np.linspace(2, 25, len(uv)).astype(np.float32)
    gt_depth = np.round(gt_depth * 4) / 4
    samples = []
    for token, factors in (('a', (2, 3)), ('b', (0.5, 2))):
        pred = np.ones((2, H, W), dtype=np.float32)
        for cam, k in enumerate(factors):
            pred[cam, uv[:, 1], uv[:, 0]] = k * gt_depth
        samples.append(
            make_sample(pred, [points(uv, gt_depth)] * 2, token=token))
    path = tmp_path / 'sub' / 'per_image.csv'
    evaluate(samples, per_image_file=str(path))
    rows = list(csv.DictReader(path.open()))
    assert [(r['token'], r['camera']) for r in rows] == [('a', 'CAM_FRONT'),
                                                         ('a', 'CAM_BACK'),
                                                         ('b', 'CAM_FRONT'),
                                                         ('b', 'CAM_BACK')]
    for row, k in zip(rows, (2, 3, 0.5, 2)):
        assert row['gt'] == 'lidar'
        assert int(row['num_used']) == len(uv)
        assert float(row['median_ratio']) == pytest.approx(1 / k, rel=1e-6)
        assert float(row['gt_median']) == pytest.approx(
            float(np.median(gt_depth)), rel=1e-6)
        assert float(row['pred_median']) == pytest.approx(
            k * float(np.median(gt_depth)), rel=1e-6)
        assert float(row['abs_rel_median']) == pytest.approx(0, abs=1e-6)
        assert float(row['abs_rel_scale_aware']) == pytest.approx(
            abs(k - 1), rel=1e-6)
    assert not list(path.parent.glob('*.tmp*'))
