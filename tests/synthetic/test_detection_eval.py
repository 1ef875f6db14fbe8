"""Detection evaluation of the synthetic world: the ground truth scores 1.

The devkit's own evaluation and mmdet3d's ``NuScenesMetric`` (through the
info files of ``tools/create_data.py``) both see every class and give mAP
and NDS of 1 to the annotations submitted as predictions.
"""
import json

import numpy as np
import torch
from mmdet3d.evaluation.metrics import NuScenesMetric
from nuscenes.eval.detection.config import config_factory
from nuscenes.eval.detection.evaluate import DetectionEval
from nuscenes.nuscenes import NuScenes

from projects.bevscope.datasets import SurroundDepthDataset
from projects.bevscope.synthetic import ground_truth_detections

CLASSES = ('car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
           'motorcycle', 'pedestrian', 'traffic_cone', 'barrier')


def _devkit_eval(nusc, submission, tmp_path):
    path = tmp_path / 'results.json'
    path.write_text(json.dumps(submission))
    evaluation = DetectionEval(
        nusc,
        config_factory('detection_cvpr_2019'),
        str(path),
        eval_set='mini_val',
        output_dir=str(tmp_path),
        verbose=False)
    metrics, _ = evaluation.evaluate()
    return evaluation, metrics.serialize()


def test_devkit_scores_the_ground_truth_one(synthetic_root, tmp_path):
    nusc = NuScenes('v1.0-mini', dataroot=synthetic_root, verbose=False)
    submission = ground_truth_detections(nusc, 'mini_val')
    evaluation, summary = _devkit_eval(nusc, submission, tmp_path)
    present = {b.detection_name for b in evaluation.gt_boxes.all}
    assert present == set(CLASSES)
    assert summary['mean_ap'] > 0.999 and summary['nd_score'] > 0.999
    for name in CLASSES:
        assert summary['mean_dist_aps'][name] > 0.999, name
    # Control: shifting every box by 3 m loses most true positives.
    for boxes in submission['results'].values():
        for box in boxes:
            box['translation'][0] += 3.0
    _, shifted = _devkit_eval(nusc, submission, tmp_path)
    assert shifted['mean_ap'] < 0.5


def test_nuscenes_metric_scores_the_ground_truth_one(synthetic_infos):
    dataset = SurroundDepthDataset(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['val'],
        frame_ids=(0, ),
        test_mode=False)
    metric = NuScenesMetric(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['val'],
        modality=dict(use_camera=True, use_lidar=False))
    metric.dataset_meta = dataset.metainfo
    samples = []
    for i in range(len(dataset)):
        info = dataset.get_data_info(i)
        gt = info['ann_info']
        # As mmengine's Evaluator hands them over: data samples as dicts.
        pred = dict(
            bboxes_3d=gt['gt_bboxes_3d'],
            labels_3d=torch.as_tensor(gt['gt_labels_3d']),
            scores_3d=torch.ones(len(gt['gt_labels_3d'])))
        samples.append(
            dict(
                pred_instances_3d=pred,
                pred_instances={},
                sample_idx=info['sample_idx']))
    labels = np.concatenate(
        [s['pred_instances_3d']['labels_3d'].numpy() for s in samples])
    assert set(labels.tolist()) == set(range(len(CLASSES)))
    metric.process(None, samples)
    res = metric.compute_metrics(metric.results)
    key = 'pred_instances_3d_NuScenes/'
    assert res[key + 'mAP'] > 0.999 and res[key + 'NDS'] > 0.999
    for name in CLASSES:
        assert res[f'{key}{name}_AP_dist_0.5'] > 0.999, name
