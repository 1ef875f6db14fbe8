"""Dense-GT evaluation on the synthetic world, through the real pipeline."""
from unittest import mock

import cv2
import numpy as np
import pytest
import torch
from mmengine.registry import init_default_scope
from mmengine.structures import PixelData

from projects.bevscope.datasets import SurroundDepthDataset
from projects.bevscope.evaluation import SurroundDepthMetric
from projects.bevscope.synthetic import load_dense_depth

PRINT_LOG = 'projects.bevscope.evaluation.depth_metric.print_log'
SIZE = (40, 64)  # network input (H, W) from the 90x160 fixture images


def pipeline(dense_first: bool):
    resize = dict(
        type='SurroundResizeCrop',
        size=SIZE,
        keep_ratio=True,
        scale_range=(1.2, 1.2),
        crop='bottom')
    dense = dict(type='LoadSurroundDenseDepth')
    steps = [
        dict(type='LoadSurroundFrames'), resize,
        dict(type='LoadSparseDepth'),
        dict(type='PackSurroundInputs')
    ]
    return steps[:2] + [dense] + steps[2:] if dense_first else steps + [dense]


@pytest.fixture(scope='module')
def dataset(synthetic_infos):
    init_default_scope('mmdet3d')
    return SurroundDepthDataset(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['val'],
        frame_ids=(0, ),
        test_mode=True,
        pipeline=pipeline(False))


def _resized_truth(sample, root, offset_error=0):
    """True depth resized and cropped as the images were, independently
    of the transform (cv2, pixel-centre nearest); ``offset_error`` shifts
    the crop."""
    out = []
    for cam, path in zip(sample.cam_names, sample.img_path):
        depth = load_dense_depth(root, path)
        aug = sample.img_aug_matrix[list(sample.cam_names).index(cam)]
        scale = aug[0, 0]
        h, w = depth.shape
        new = (round(w * scale), round(h * scale))
        big = cv2.resize(depth, new, interpolation=cv2.INTER_NEAREST_EXACT)
        x0 = int(round(0.5 * (scale - 1) - aug[0, 2])) + offset_error
        y0 = int(round(0.5 * (scale - 1) - aug[1, 2]))
        out.append(big[y0:y0 + SIZE[0], x0:x0 + SIZE[1]])
    return np.stack(out)


def _evaluate(samples, preds, **kwargs):
    metric = SurroundDepthMetric(**kwargs)
    for sample, pred in zip(samples, preds):
        sample = sample.clone()
        pred = np.where(pred > 0, pred, 200.0)  # sky: any positive depth
        sample.pred_depth = PixelData(depth=torch.from_numpy(pred))
        metric.process(None, [sample])
    with mock.patch(PRINT_LOG):
        return metric.compute_metrics(metric.results)


def test_true_depth_scores_zero_on_dense_gt_and_a_floor_on_lidar(
        dataset, synthetic_infos):
    root = synthetic_infos['data_root']
    samples = [dataset[i]['data_samples'] for i in range(len(dataset))]
    dense = np.stack([s.gt_dense_depth for s in samples])
    assert dense.shape == (len(samples), 6) + SIZE and (dense > 0).mean() > .5
    truth = [_resized_truth(s, root) for s in samples]
    res = _evaluate(samples, truth, gt=('lidar', 'dense'))
    # The transform reads the depth the images were resized from ...
    assert res['scale_aware/dense/abs_rel'] < 0.01
    assert res['scale_aware/dense/a1'] > 0.99
    # ... while the sparse LiDAR GT, not motion-compensated, leaves a floor
    # (from the LiDAR-to-camera time on moving objects and the ego).
    assert res['scale_aware/abs_rel'] > 2 * res['scale_aware/dense/abs_rel']
    assert res['scale_aware/abs_rel'] < 0.1
    # A crop one pixel off, or depth 10 % too far, is seen.
    off = [_resized_truth(s, root, offset_error=1) for s in samples]
    assert _evaluate(samples, off, gt='dense')['scale_aware/dense/abs_rel'] > \
        3 * res['scale_aware/dense/abs_rel']
    far = _evaluate(samples, [1.1 * t for t in truth], gt='dense')
    assert far['scale_aware/dense/abs_rel'] == pytest.approx(0.1, abs=0.01)
    assert far['dense/abs_rel'] < 0.01


def test_before_or_after_packing_the_same(synthetic_infos, dataset):
    before = SurroundDepthDataset(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['val'],
        frame_ids=(0, ),
        test_mode=True,
        pipeline=pipeline(True))
    # LoadSurroundDenseDepth before packing adds a key PackSurroundInputs
    # may not pack; the transform itself gives the same array.
    t = before.pipeline.transforms
    results = before.get_data_info(0)
    for step in t[:3]:
        results = step(results)
    np.testing.assert_array_equal(results['gt_dense_depth'],
                                  dataset[0]['data_samples'].gt_dense_depth)


def test_missing_dense_depth_names_the_file(synthetic_infos, tmp_path):
    from projects.bevscope.datasets.transforms import LoadSurroundDenseDepth
    sample = dict(
        img_path=[str(tmp_path / 'samples' / 'CAM_FRONT' / 'x.jpg')],
        img_aug_matrix=np.eye(3)[None],
        img_shape=(4, 4),
        ori_shape=(4, 4),
        cam_names=['CAM_FRONT'],
        token='tok_q')
    with pytest.raises(
            FileNotFoundError, match='depth_dense/CAM_FRONT/x.png.*tok_q'):
        LoadSurroundDenseDepth()(sample)
