"""nuScenes detection metrics on exactly the samples evaluated.

mmdet3d's ``NuScenesMetric`` hands the devkit a predefined split
(``mini_val`` for ``v1.0-mini``, ``val`` for ``v1.0-trainval``), and the
devkit asserts that the predictions cover every sample of that split. So it
cannot score a subset (``indices`` of a dataset) or training samples, which
the overfit check of a detection head needs (docs/detection.md "Can the head
learn?"). :class:`SubsetNuScenesMetric` is ``NuScenesMetric`` with one
change: the ground truth is that of the sample tokens the predictions name,
from any split, through the devkit's own ``load_gt_of_sample_tokens``; the
matching, the APs, TP errors and NDS are the devkit's, unchanged.
"""
import os.path as osp
from typing import Dict, List, Optional

import mmengine
from mmdet3d.evaluation.metrics import NuScenesMetric
from mmdet3d.registry import METRICS
from nuscenes.eval.common.loaders import (add_center_dist, filter_eval_boxes,
                                          load_gt_of_sample_tokens,
                                          load_prediction_of_sample_tokens)
from nuscenes.eval.detection.data_classes import DetectionBox
from nuscenes.eval.detection.evaluate import DetectionEval


class SampleTokensEval(DetectionEval):
    """The devkit's ``DetectionEval`` on the samples a result file names.

    ``DetectionEval.__init__`` loads the ground truth of a split; this one
    loads that of the result file's sample tokens (the devkit's
    ``load_gt_of_sample_tokens``) and then filters both sides as the devkit
    does. ``evaluate`` and ``main`` are the devkit's.

    Args:
        nusc (NuScenes): The devkit's tables.
        config (DetectionConfig): Class ranges, distance thresholds.
        result_path (str): nuScenes result JSON (``results`` keyed by
            sample token).
        output_dir (str): Where ``metrics_summary.json`` goes.

    Raises:
        ValueError: A sample token of the results that the tables under
            ``nusc.dataroot`` do not know.
    """

    def __init__(self, nusc, config, result_path: str,
                 output_dir: str) -> None:
        tokens = list(mmengine.load(result_path)['results'])  # file order
        known = {s['token'] for s in nusc.sample}
        unknown = [t for t in tokens if t not in known]
        if unknown:
            raise ValueError(f'SubsetNuScenesMetric: {result_path} names '
                             f'{len(unknown)} sample token(s) the tables '
                             f'under {nusc.dataroot} do not know, e.g. '
                             f'{unknown[0]}')
        self.nusc, self.cfg, self.result_path = nusc, config, result_path
        self.eval_set, self.output_dir, self.verbose = ('samples', output_dir,
                                                        False)
        self.plot_dir = osp.join(output_dir, 'plots')
        mmengine.mkdir_or_exist(self.plot_dir)
        pred, self.meta = load_prediction_of_sample_tokens(
            result_path,
            config.max_boxes_per_sample,
            DetectionBox,
            sample_tokens=tokens)
        gt = load_gt_of_sample_tokens(nusc, tokens, DetectionBox)
        self.pred_boxes = filter_eval_boxes(nusc, add_center_dist(nusc, pred),
                                            config.class_range)
        self.gt_boxes = filter_eval_boxes(nusc, add_center_dist(nusc, gt),
                                          config.class_range)
        self.sample_tokens = self.gt_boxes.sample_tokens


@METRICS.register_module()
class SubsetNuScenesMetric(NuScenesMetric):
    """``NuScenesMetric`` scored on the evaluated samples only.

    Same arguments and outputs as mmdet3d's ``NuScenesMetric`` (``ann_file``
    is the info file of the evaluated dataset, e.g. the training split);
    the ground truth is restricted to the samples the evaluation predicted,
    so a dataset's ``indices`` or any split can be scored.
    """

    def _evaluate_single(
            self,
            result_path: str,
            classes: Optional[List[str]] = None,
            result_name: str = 'pred_instances_3d') -> Dict[str, float]:
        """The devkit's detection metrics on the result file's samples.

        Args:
            result_path (str): Path of the nuScenes result JSON.
            classes (list[str], optional): Class names. Defaults to None.
            result_name (str): Metric prefix. Defaults to
                'pred_instances_3d'.

        Returns:
            dict[str, float]: As ``NuScenesMetric``: ``<result_name>_NuScenes/
            mAP``, ``NDS``, per-class APs and TP errors.
        """
        from nuscenes import NuScenes

        output_dir = osp.dirname(result_path)
        nusc = NuScenes(
            version=self.version, dataroot=self.data_root, verbose=False)
        SampleTokensEval(nusc, self.eval_detection_configs, result_path,
                         output_dir).main(render_curves=False)
        metrics = mmengine.load(osp.join(output_dir, 'metrics_summary.json'))
        prefix = f'{result_name}_NuScenes'
        detail = {}
        for name in classes or []:
            for k, v in metrics['label_aps'][name].items():
                detail[f'{prefix}/{name}_AP_dist_{k}'] = float(f'{v:.4f}')
            for k, v in metrics['label_tp_errors'][name].items():
                detail[f'{prefix}/{name}_{k}'] = float(f'{v:.4f}')
        for k, v in metrics['tp_errors'].items():
            detail[f'{prefix}/{self.ErrNameMapping[k]}'] = float(f'{v:.4f}')
        detail[f'{prefix}/NDS'] = metrics['nd_score']
        detail[f'{prefix}/mAP'] = metrics['mean_ap']
        return detail


__all__ = ['SampleTokensEval', 'SubsetNuScenesMetric']
