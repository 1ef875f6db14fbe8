"""SubsetNuScenesMetric: the devkit's detection metrics on any samples.

The ground truth submitted as predictions scores 1 on a subset of the
training split (which mmdet3d's NuScenesMetric and the devkit's split
evaluation refuse); on a whole split, with imperfect predictions, every
figure equals the devkit's own split evaluation.
"""
import copy
import json

import pytest
import torch
from nuscenes.eval.detection.config import config_factory
from nuscenes.eval.detection.evaluate import DetectionEval
from nuscenes.nuscenes import NuScenes

from projects.bevscope.datasets import SurroundDepthDataset
from projects.bevscope.evaluation import SampleTokensEval, SubsetNuScenesMetric
from projects.bevscope.synthetic import ground_truth_detections


@pytest.fixture(scope='module')
def nusc(synthetic_root):
    return NuScenes('v1.0-mini', dataroot=synthetic_root, verbose=False)


def _write(submission, path):
    path.write_text(json.dumps(submission))
    return str(path)


def _subset(submission, tokens):
    out = copy.deepcopy(submission)
    out['results'] = {t: out['results'][t] for t in tokens}
    return out


def _summary(evaluation):
    metrics, _ = evaluation.evaluate()
    return metrics.serialize()


def test_training_samples_subset_scores_its_ground_truth_one(nusc, tmp_path):
    full = ground_truth_detections(nusc, 'mini_train')
    tokens = sorted(full['results'])[:2]
    assert len(full['results']) > 2
    path = _write(_subset(full, tokens), tmp_path / 'subset.json')
    cfg = config_factory('detection_cvpr_2019')
    evaluation = SampleTokensEval(nusc, cfg, path, str(tmp_path))
    assert evaluation.sample_tokens == tokens
    present = {b.detection_name for b in evaluation.gt_boxes.all}
    assert len(present) >= 5
    summary = _summary(evaluation)
    for name, ap in summary['mean_dist_aps'].items():
        # a class without ground truth in these samples scores 0
        assert ap == pytest.approx(1.0 if name in present else 0.0), name
    # What it replaces: the devkit's split evaluation wants every sample.
    with pytest.raises(AssertionError, match="doesn't match"):
        DetectionEval(
            nusc,
            cfg,
            path,
            eval_set='mini_train',
            output_dir=str(tmp_path),
            verbose=False)


def _degrade(submission):
    """Every other box moved 1.5 m along x, every third one dropped."""
    out = copy.deepcopy(submission)
    for token, boxes in out['results'].items():
        kept = []
        for i, box in enumerate(boxes):
            if i % 3 == 2:
                continue
            if i % 2:
                box['translation'][0] += 1.5
            box['detection_score'] = 1.0 - 0.01 * (i % 7)
            kept.append(box)
        out['results'][token] = kept
    return out


def test_whole_split_equals_the_devkit(nusc, tmp_path):
    submission = _degrade(ground_truth_detections(nusc, 'mini_val'))
    path = _write(submission, tmp_path / 'val.json')
    cfg = config_factory('detection_cvpr_2019')
    ours = _summary(SampleTokensEval(nusc, cfg, path, str(tmp_path)))
    devkit = _summary(
        DetectionEval(
            nusc,
            cfg,
            path,
            eval_set='mini_val',
            output_dir=str(tmp_path),
            verbose=False))
    assert 0.2 < devkit['mean_ap'] < 0.95  # not a trivial submission
    assert ours['mean_ap'] == devkit['mean_ap']
    assert ours['nd_score'] == devkit['nd_score']
    assert ours['label_aps'] == devkit['label_aps']


def test_unknown_sample_token_is_named(nusc, tmp_path):
    full = ground_truth_detections(nusc, 'mini_val')
    token = sorted(full['results'])[0]
    bad = _subset(full, [token])
    bad['results']['not-a-sample-token'] = bad['results'].pop(token)
    path = _write(bad, tmp_path / 'bad.json')
    with pytest.raises(ValueError, match='not-a-sample-token'):
        SampleTokensEval(nusc, config_factory('detection_cvpr_2019'), path,
                         str(tmp_path))


@pytest.mark.parametrize('shift, expect', [(0.0, 'one'), (3.0, 'low')])
def test_metric_scores_dataset_indices_of_the_training_split(
        synthetic_infos, shift, expect):
    """Through mmengine's process/compute_metrics, as a config runs it."""
    dataset = SurroundDepthDataset(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['train'],
        frame_ids=(0, ),
        indices=2,
        test_mode=False)
    metric = SubsetNuScenesMetric(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['train'],
        modality=dict(use_camera=True, use_lidar=False))
    metric.dataset_meta = dataset.metainfo
    samples = []
    for i in range(len(dataset)):
        info = dataset.get_data_info(i)
        gt = info['ann_info']
        boxes = gt['gt_bboxes_3d'].clone()
        boxes.tensor[:, 0] += shift
        samples.append(
            dict(
                pred_instances_3d=dict(
                    bboxes_3d=boxes,
                    labels_3d=torch.as_tensor(gt['gt_labels_3d']),
                    scores_3d=torch.ones(len(gt['gt_labels_3d']))),
                pred_instances={},
                sample_idx=info['sample_idx']))
    metric.process(None, samples)
    res = metric.compute_metrics(metric.results)
    key = 'pred_instances_3d_NuScenes/'
    present = {
        dataset.metainfo['classes'][label]
        for s in samples
        for label in s['pred_instances_3d']['labels_3d'].tolist()
    }
    assert len(present) >= 5
    for name in present:
        ap = res[f'{key}{name}_AP_dist_1.0']
        assert ap > 0.999 if expect == 'one' else ap < 0.5, name
