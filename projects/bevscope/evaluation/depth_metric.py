"""Surround-view depth metric: SurroundDepth's protocol, made cheap."""
from collections.abc import Mapping
from typing import Dict, List, Optional, Sequence, Union

import numpy as np
import torch
from mmdet3d.registry import METRICS
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log
from mmengine.structures import BaseDataElement
from terminaltables import AsciiTable

from ..utils.fileio import atomic_open
from .functional import (DEPTH_METRICS, compute_depth_errors, match_lidar,
                         median_ratio, pixels_to_input, scale_depth)

#: Scaling protocols, each always reported; 'median' gives the headline keys.
PROTOCOLS = ('median', 'scale_aware')
#: Ground-truth kinds: sparse LiDAR points, or dense true depth (synthetic).
GT_KINDS = ('lidar', 'dense')
#: Column headers of the printed tables, in :data:`DEPTH_METRICS` order.
TABLE_HEADERS = ('Abs Rel', 'Sq Rel', 'RMSE', 'RMSE log', 'a1', 'a2', 'a3')


@METRICS.register_module()
class SurroundDepthMetric(BaseMetric):
    """Depth errors of surround-view predictions at sparse LiDAR points.

    Protocol (SurroundDepth's, on nuScenes val):

    - Ground truth: the sparse ``gt_depth`` points (u, v, depth) of each
      camera at the original image resolution, kept where
      ``eval_min_depth < depth < eval_max_depth`` (independent of the
      network's disparity range).
    - Prediction read at the GT pixels: (u, v) is mapped through the
      sample's ``img_aug_matrix`` into the network input and the
      input-resolution prediction is sampled bilinearly there (pixel
      centres at integer coordinates, as ``grid_sample(align_corners=
      False)``). This equals upsampling the prediction to the original size
      and reading it at the GT pixels, at the cost of M reads per image.
      GT points that the crop removed from the input are not scored.
    - Two protocols, both always reported: ``median``, the prediction of
      each camera image multiplied by ``median(gt) / median(pred)``; and
      ``scale_aware``, no scaling (the metric-scale claim). After scaling
      the prediction is clamped to ``[eval_min_depth, eval_max_depth]``.
    - Errors (:func:`~projects.bevscope.evaluation.compute_depth_errors`):
      Abs Rel, Sq Rel (the standard ``mean((d - p)^2 / d)``, not the
      appendix's ``mean(((d - p) / d)^2)``), RMSE, RMSE log, a1, a2, a3.
      They are computed per camera image, averaged over the images of each
      camera, and ``all`` is the mean of the camera means (every camera
      weighs the same, whatever its number of images or points). An image
      without a usable GT point is left out of its camera's mean.
    - Dynamic subset (paper Table 3): the samples with at least
      ``dynamic_min_objects`` annotated objects (metainfo
      ``object_speeds``) faster than ``dynamic_speed_thr``; the defaults, 2
      objects faster than 10 m/s (36 km/h), are the paper's "more than one
      fast-moving object", with "fast" set at urban traffic speed (the
      synthetic world's fast cars exceed it too).
    - Moving objects: the errors at the GT points inside the 2D boxes
      (``gt_depth_boxes``) of objects faster than ``moving_speed_thr``
      (1 m/s by default, above the jitter of annotation-derived speeds and
      below walking pace). Median scaling uses the whole image's ratio, so
      these numbers show how the moving objects sit in the scene's scale.
    - Ground truth kinds (``gt``): ``'lidar'``, the sparse points above;
      ``'dense'``, the dense true depth of the synthetic world
      (``gt_dense_depth``, (N, H, W) at the network input resolution, 0
      where there is none; see ``LoadSurroundDenseDepth``), scored at every
      pixel with depth in range, with the same protocols, subsets and
      clamping (a pixel is inside a box when its original-resolution
      position, through ``img_aug_matrix``, is). The sparse LiDAR GT is
      not motion-compensated between the LiDAR and camera times, so on
      moving objects even the true depth scores Abs Rel ~0.09 against it;
      the dense GT has no such floor. ``gt=('lidar', 'dense')`` reports
      both, side by side.

    Returned keys (mmengine prefixes ``depth/``), built as
    ``[scale_aware/][dense/][dynamic/ | moving_objects/][CAMERA/]metric``:
    ``abs_rel`` ... ``a3`` ('all', median scaling, LiDAR GT; the
    headline), ``scale_aware/abs_rel``, ``CAM_FRONT/abs_rel``,
    ``scale_aware/CAM_FRONT/abs_rel``, ``dynamic/abs_rel``,
    ``moving_objects/abs_rel``, ``scale_aware/dynamic/abs_rel`` and so on;
    the dense GT's keys carry ``dense/`` (``dense/abs_rel``,
    ``scale_aware/dense/CAM_FRONT/abs_rel``, ...).
    Subsets give only their 'all' row as keys; the tables printed to the
    log show every camera. An empty subset is left out with a log line.

    Required data-sample fields (a ``Det3DDataSample`` or its ``to_dict()``,
    as mmengine's Evaluator passes it): ``pred_depth`` (PixelData with
    ``depth`` (N, H, W) in metres at network input resolution),
    ``gt_depth`` (list of N float32 arrays (M_i, 3)) for the LiDAR GT and
    ``gt_dense_depth`` ((N, H, W) array) for the dense GT, metainfo
    ``cam_names`` (N) and ``img_aug_matrix`` (N, 3, 3). Optional:
    ``object_speeds`` (K,) for the dynamic subset, ``gt_depth_boxes`` (list
    of N arrays (K_i, 5): x1, y1, x2, y2 at original resolution, speed) for
    the moving-object errors.

    Args:
        eval_min_depth (float): GT kept above this depth (m), and the lower
            clamp of the prediction. Defaults to 0.1.
        eval_max_depth (float): GT kept below this depth (m), and the upper
            clamp of the prediction. Defaults to 80.0.
        dynamic_speed_thr (float): Speed (m/s) above which an annotated
            object counts as fast for the dynamic subset. Defaults to 10.0.
        dynamic_min_objects (int): A sample is dynamic when at least this
            many objects are fast. Defaults to 2.
        moving_speed_thr (float): Speed (m/s) above which a GT box counts
            as a moving object. Defaults to 1.0.
        gt (str | Sequence[str]): Ground truth kind(s) from
            :data:`GT_KINDS`, in report order. Defaults to 'lidar'.
        collect_device (str): Device for collecting results across ranks,
            'cpu' or 'gpu'. Defaults to 'cpu'.
        prefix (str, optional): Prefix of the metric names; None gives
            ``default_prefix`` ('depth'). Defaults to None.
        collect_dir (str, optional): Directory for collecting results with
            ``collect_device='cpu'``. Defaults to None.
        per_image_file (str, optional): Also write one CSV row per scored
            camera image and GT kind: ``token, camera, gt, dynamic,
            num_used, gt_median, pred_median, median_ratio`` (the median
            protocol's factor, ``median(gt) / median(pred)``), and Abs Rel
            and Sq Rel under both protocols; where the scale-aware tail
            sits (docs/evaluation.md). Written through a temporary file
            and a rename. Defaults to None.
    """
    default_prefix: Optional[str] = 'depth'

    def __init__(self,
                 eval_min_depth: float = 0.1,
                 eval_max_depth: float = 80.0,
                 dynamic_speed_thr: float = 10.0,
                 dynamic_min_objects: int = 2,
                 moving_speed_thr: float = 1.0,
                 gt: Union[str, Sequence[str]] = 'lidar',
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None,
                 collect_dir: Optional[str] = None,
                 per_image_file: Optional[str] = None) -> None:
        super().__init__(
            collect_device=collect_device,
            prefix=prefix,
            collect_dir=collect_dir)
        if not 0 < eval_min_depth < eval_max_depth:
            raise ValueError('SurroundDepthMetric needs 0 < eval_min_depth < '
                             f'eval_max_depth, got {eval_min_depth} and '
                             f'{eval_max_depth}')
        if dynamic_min_objects < 1:
            raise ValueError('dynamic_min_objects must be >= 1, got '
                             f'{dynamic_min_objects}')
        kinds = (gt, ) if isinstance(gt, str) else tuple(gt)
        if not kinds or len(
                set(kinds)) != len(kinds) or not set(kinds) <= set(GT_KINDS):
            raise ValueError(f'SurroundDepthMetric: gt must be one or more '
                             f'distinct kinds of {GT_KINDS}, got {gt!r}')
        self.gt_kinds = kinds
        self.eval_min_depth = eval_min_depth
        self.eval_max_depth = eval_max_depth
        self.dynamic_speed_thr = dynamic_speed_thr
        self.dynamic_min_objects = dynamic_min_objects
        self.moving_speed_thr = moving_speed_thr
        self.per_image_file = per_image_file

    def process(self, data_batch: Optional[dict],
                data_samples: Sequence[dict]) -> None:
        """Score every camera image of a batch; keep small CPU results.

        Args:
            data_batch (dict, optional): The batch from the dataloader
                (unused: the data samples carry prediction and GT).
            data_samples (Sequence[dict]): The model's outputs, as dicts
                (``to_dict()`` of ``Det3DDataSample``, what mmengine's
                Evaluator passes) or as ``Det3DDataSample`` themselves.
        """
        for data_sample in data_samples:
            if isinstance(data_sample, BaseDataElement):
                data_sample = data_sample.to_dict()
            self.results.append(self._process_sample(data_sample))

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        """Reduce the per-image errors to per-camera and 'all' metrics.

        Args:
            results (list[dict]): The results of :meth:`process` from all
                ranks.

        Returns:
            dict[str, float]: The metrics, keys as in the class docstring.
        """
        if not results:
            raise ValueError(
                'SurroundDepthMetric got no samples: check the val/test '
                'dataloader and that the model sets `pred_depth`')
        metrics = {}
        for kind in self.gt_kinds:
            metrics.update(self._compute_kind(results, kind))
        if self.per_image_file:
            self._write_per_image(results)
        return metrics

    def _write_per_image(self, results: List[dict]) -> None:
        """The per-image rows of ``per_image_file`` (see the class)."""
        import csv
        import os
        columns = [
            'token', 'camera', 'gt', 'dynamic', 'num_used', 'gt_median',
            'pred_median', 'median_ratio', 'abs_rel_median', 'sq_rel_median',
            'abs_rel_scale_aware', 'sq_rel_scale_aware'
        ]
        rows = []
        for sample in results:
            for cam, image in sample['cams'].items():
                for kind in self.gt_kinds:
                    res = image[kind]
                    full = res['full']
                    if full['median'] is None:
                        continue
                    rows.append([
                        sample['token'], cam, kind, sample['dynamic'],
                        res['num_used'], res['gt_median'], res['pred_median'],
                        res['median_ratio'], full['median']['abs_rel'],
                        full['median']['sq_rel'],
                        full['scale_aware']['abs_rel'],
                        full['scale_aware']['sq_rel']
                    ])
        path = os.path.abspath(self.per_image_file)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with atomic_open(path, 'w', newline='') as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            writer.writerows(rows)
        print_log(
            f'SurroundDepthMetric: {len(rows)} per-image rows written to '
            f'{path}',
            logger='current')

    def _compute_kind(self, results: List[dict],
                      kind: str) -> Dict[str, float]:
        """The metrics of one ground-truth kind (see the class docstring).

        Args:
            results (list[dict]): The results of :meth:`process`.
            kind (str): One of :attr:`gt_kinds`.

        Returns:
            dict[str, float]: The metrics, keys with ``dense/`` for the
            dense GT.
        """
        images = [
            sample['cams'][cam][kind] for sample in results
            for cam in sample['cams']
        ]
        what = 'GT depth point' if kind == 'lidar' else 'dense GT pixel'
        num_used = sum(image['num_used'] for image in images)
        if num_used == 0:
            raise ValueError(
                f'SurroundDepthMetric: no {what} survived in '
                f'{len(results)} samples ({len(images)} camera images): '
                f"{sum(i['num_gt'] for i in images)} in all, "
                f"{sum(i['num_in_range'] for i in images)} within "
                f'({self.eval_min_depth}, {self.eval_max_depth}) m, none '
                'inside the network input. Check `gt_depth` / '
                '`gt_dense_depth`, `img_aug_matrix` and the evaluation '
                'depth range')
        num_empty = sum(image['num_used'] == 0 for image in images)
        if num_empty:
            print_log(
                f'SurroundDepthMetric ({kind} GT): {num_empty} of '
                f'{len(images)} camera images have no usable GT and are '
                'left out',
                logger='current')

        no_speeds = sum(sample['dynamic'] is None for sample in results)
        dynamic = [s for s in results if s['dynamic']]
        subsets = dict(
            full=(results, 'full'),
            dynamic=(dynamic, 'full'),
            moving_objects=(results, 'moving_objects'))
        metrics = {}
        for subset, (samples, region) in subsets.items():
            for protocol in PROTOCOLS:
                table = self._reduce(samples, kind, region, protocol)
                if table is None:
                    continue
                self._log_table(table, kind, subset, protocol, len(samples))
                # 'all' first: the headline leads the logged line
                rows = ['all']
                if subset == 'full':
                    rows += [row for row in table['rows'] if row != 'all']
                for row in rows:
                    for name, value in table['rows'][row].items():
                        parts = [
                            protocol if protocol != 'median' else None,
                            kind if kind != 'lidar' else None,
                            subset if subset != 'full' else None,
                            row if row != 'all' else None, name
                        ]
                        metrics['/'.join(p for p in parts if p)] = value
        if not dynamic:
            print_log(
                f'SurroundDepthMetric: dynamic subset empty (no sample of '
                f'{len(results)} has >= {self.dynamic_min_objects} objects '
                f'faster than {self.dynamic_speed_thr} m/s; {no_speeds} '
                'without `object_speeds`); not reported',
                logger='current')
        if not any(image['moving_objects']['median'] is not None
                   for image in images):
            print_log(
                f'SurroundDepthMetric ({kind} GT): no GT inside the box of '
                f'an object faster than {self.moving_speed_thr} m/s; '
                'moving_objects not reported',
                logger='current')
        return metrics

    def _process_sample(self, sample: dict) -> dict:
        """Per-camera errors of one data sample (dict form).

        Args:
            sample (dict): One data sample as a flat dict.

        Returns:
            dict: ``token``, ``dynamic`` (bool, None without
            ``object_speeds``) and ``cams``, camera name -> the result of
            :meth:`_process_image`.
        """
        token = sample.get('token', sample.get('sample_idx', '<unknown>'))
        gt_keys = dict(lidar='gt_depth', dense='gt_dense_depth')
        needed = [gt_keys[kind] for kind in self.gt_kinds]
        for key in ('pred_depth', *needed, 'cam_names', 'img_aug_matrix'):
            if key not in sample:
                raise KeyError(f'SurroundDepthMetric: data sample {token} '
                               f'has no `{key}`')
        pred = sample['pred_depth']
        if isinstance(pred, BaseDataElement):
            pred = pred.to_dict()
        depth = torch.as_tensor(
            pred['depth'] if isinstance(pred, Mapping) else pred)
        cam_names = list(sample['cam_names'])
        gt_depth = sample.get('gt_depth')
        dense = sample.get('gt_dense_depth')
        aug = torch.as_tensor(np.asarray(sample['img_aug_matrix']))
        boxes = sample.get('gt_depth_boxes')
        num_cams = len(cam_names)
        if depth.dim() != 3 or depth.shape[0] != num_cams:
            raise ValueError(
                f'SurroundDepthMetric: sample {token}: `pred_depth.depth` '
                f'must be (N, H, W) with N = {num_cams} cameras, got '
                f'{tuple(depth.shape)}')
        if aug.shape != (num_cams, 3, 3) or ('lidar' in self.gt_kinds
                                             and len(gt_depth) != num_cams):
            raise ValueError(
                f'SurroundDepthMetric: sample {token}: `gt_depth` has '
                f'{len(gt_depth or [])} entries and `img_aug_matrix` shape '
                f'{tuple(aug.shape)}, expected {num_cams} cameras')
        if 'dense' in self.gt_kinds:
            if isinstance(dense, BaseDataElement):
                dense = dense.to_dict()
            if isinstance(dense, Mapping):
                dense = dense['depth']
            dense = torch.as_tensor(np.asarray(dense, dtype=np.float32))
            if dense.shape != depth.shape:
                raise ValueError(
                    f'SurroundDepthMetric: sample {token}: '
                    f'`gt_dense_depth` is {tuple(dense.shape)}, the '
                    f'prediction {tuple(depth.shape)}; the dense GT must be '
                    'at the network input resolution (place '
                    'LoadSurroundDenseDepth after the resize)')
        if boxes is not None and len(boxes) != num_cams:
            raise ValueError(
                f'SurroundDepthMetric: sample {token}: `gt_depth_boxes` has '
                f'{len(boxes)} entries, expected {num_cams} cameras')

        speeds = sample.get('object_speeds')
        dynamic = None
        if speeds is not None:
            num_fast = int(np.sum(np.asarray(speeds) > self.dynamic_speed_thr))
            dynamic = num_fast >= self.dynamic_min_objects
        cams = {}
        for i, cam in enumerate(cam_names):
            cam_boxes = None if boxes is None else boxes[i]
            where = f'{token} {cam}'
            cams[cam] = {}
            if 'lidar' in self.gt_kinds:
                cams[cam]['lidar'] = self._process_image(
                    depth[i], gt_depth[i], aug[i], cam_boxes, where)
            if 'dense' in self.gt_kinds:
                cams[cam]['dense'] = self._process_dense(
                    depth[i], dense[i], aug[i], cam_boxes, where)
        return dict(token=token, dynamic=dynamic, cams=cams)

    def _process_image(self, depth: torch.Tensor, gt: np.ndarray,
                       aug: torch.Tensor, boxes: Optional[np.ndarray],
                       where: str) -> dict:
        """Errors of one camera image under both protocols.

        Args:
            depth (Tensor): Predicted depth at input resolution, (H, W).
            gt (np.ndarray): GT points (u, v, depth), original res, (M, 3).
            aug (Tensor): ``img_aug_matrix`` of this camera, (3, 3).
            boxes (np.ndarray, optional): (K, 5) x1, y1, x2, y2, speed.
            where (str): Sample token and camera, for error messages.

        Returns:
            dict: ``num_gt``, ``num_in_range``, ``num_used`` point counts
            and, for ``full`` and ``moving_objects``, a dict protocol ->
            errors (dict) or None where no point is left.
        """
        gt = torch.as_tensor(np.asarray(gt, dtype=np.float32))
        if gt.dim() != 2 or gt.shape[1] != 3:
            raise ValueError(f'SurroundDepthMetric: {where}: `gt_depth` must '
                             f'be (M, 3) (u, v, depth), got {tuple(gt.shape)}')
        depth_range = (self.eval_min_depth, self.eval_max_depth)
        match = match_lidar(depth, gt, aug, depth_range)
        result = dict(
            num_gt=len(gt),
            num_in_range=match['num_in_range'],
            num_used=0,
            full=dict.fromkeys(PROTOCOLS),
            moving_objects=dict.fromkeys(PROTOCOLS))
        if result['num_in_range'] == 0:
            return result
        return self._score(result, match['gt'], match['pred'],
                           self._in_moving_boxes(match['uv'], boxes), where)

    def _process_dense(self, depth: torch.Tensor, gt: torch.Tensor,
                       aug: torch.Tensor, boxes: Optional[np.ndarray],
                       where: str) -> dict:
        """Errors of one camera image against its dense GT.

        Args:
            depth (Tensor): Predicted depth at input resolution, (H, W).
            gt (Tensor): True depth at input resolution, (H, W), 0 = none.
            aug (Tensor): ``img_aug_matrix`` of this camera, (3, 3).
            boxes (np.ndarray, optional): (K, 5) x1, y1, x2, y2, speed.
            where (str): Sample token and camera, for error messages.

        Returns:
            dict: as :meth:`_process_image`.
        """
        gt = gt.to(depth.device).float()
        valid = (gt > self.eval_min_depth) & (gt < self.eval_max_depth)
        result = dict(
            num_gt=int((gt > 0).sum()),
            num_in_range=int(valid.sum()),
            num_used=0,
            full=dict.fromkeys(PROTOCOLS),
            moving_objects=dict.fromkeys(PROTOCOLS))
        if result['num_in_range'] == 0:
            return result
        v, u = torch.nonzero(valid, as_tuple=True)
        uv = torch.stack([u, v], dim=1).double().cpu()
        # Input pixels back to the original image, for the boxes.
        original = pixels_to_input(uv, torch.linalg.inv(aug.double()))
        pred = depth[valid].cpu().numpy().astype(np.float64)
        return self._score(result, gt[valid].cpu().numpy().astype(np.float64),
                           pred, self._in_moving_boxes(original.numpy(),
                                                       boxes), where)

    def _score(self, result: dict, gt: np.ndarray, pred: np.ndarray,
               moving: np.ndarray, where: str) -> dict:
        """Fill ``result`` with the errors of matched GT and predictions.

        Args:
            result (dict): The image's result with its point counts.
            gt (np.ndarray): (M,) GT depths in range. pred (np.ndarray):
                (M,) predicted depths there.
            moving (np.ndarray): (M,) bool, inside a moving object's box.
            where (str): Sample token and camera, for error messages.

        Returns:
            dict: ``result`` with ``num_used``, ``full`` and
            ``moving_objects`` (protocol -> errors or None).
        """
        result['num_used'] = len(gt)
        if len(gt) == 0:
            return result
        bad = ~(np.isfinite(pred) & (pred > 0))
        if bad.any():
            raise ValueError(
                f'SurroundDepthMetric: {where}: the predicted depth is '
                f'non-finite or non-positive at {int(bad.sum())} of '
                f'{len(pred)} GT pixels')
        ratios = dict(median=median_ratio(gt, pred), scale_aware=1.0)
        result['median_ratio'] = float(ratios['median'])
        result['gt_median'] = float(np.median(gt))
        result['pred_median'] = float(np.median(pred))
        for protocol, ratio in ratios.items():
            scaled = scale_depth(pred, ratio,
                                 (self.eval_min_depth, self.eval_max_depth))
            result['full'][protocol] = compute_depth_errors(gt, scaled)
            if moving.any():
                result['moving_objects'][protocol] = compute_depth_errors(
                    gt[moving], scaled[moving])
        return result

    def _in_moving_boxes(self, uv: np.ndarray,
                         boxes: Optional[np.ndarray]) -> np.ndarray:
        """Which GT pixels lie inside the box of a moving object.

        Args:
            uv (np.ndarray): GT pixels at original resolution, (M, 2).
            boxes (np.ndarray, optional): (K, 5) x1, y1, x2, y2, speed.

        Returns:
            np.ndarray: (M,) bool.
        """
        if boxes is None or len(boxes) == 0:
            return np.zeros(len(uv), dtype=bool)
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
        boxes = boxes[boxes[:, 4] > self.moving_speed_thr]
        u, v = uv[:, :1], uv[:, 1:]
        inside = ((u >= boxes[:, 0]) & (u <= boxes[:, 2]) & (v >= boxes[:, 1])
                  & (v <= boxes[:, 3]))
        return inside.any(axis=1)

    def _reduce(self, samples: List[dict], kind: str, region: str,
                protocol: str) -> Optional[Dict[str, dict]]:
        """Per-camera means of per-image errors, and their mean 'all'.

        Args:
            samples (list[dict]): Results of :meth:`_process_sample`.
            kind (str): Ground-truth kind, one of :data:`GT_KINDS`.
            region (str): 'full' or 'moving_objects'.
            protocol (str): One of :data:`PROTOCOLS`.

        Returns:
            dict, optional: ``rows``, row (camera names in order of
            appearance, then 'all') -> metric name -> value, and
            ``num_images``, row -> images averaged; None when no image has
            errors.
        """
        per_cam: Dict[str, List[dict]] = {}
        for sample in samples:
            for cam, image in sample['cams'].items():
                errors = image[kind][region][protocol]
                if errors is not None:
                    per_cam.setdefault(cam, []).append(errors)
        if not per_cam:
            return None
        table = {
            cam: {
                name: float(np.mean([e[name] for e in errors]))
                for name in DEPTH_METRICS
            }
            for cam, errors in per_cam.items()
        }
        table['all'] = {
            name: float(np.mean([row[name] for row in table.values()]))
            for name in DEPTH_METRICS
        }
        num_images = {cam: len(errors) for cam, errors in per_cam.items()}
        num_images['all'] = sum(num_images.values())
        return dict(rows=table, num_images=num_images)

    def _log_table(self, table: dict, kind: str, subset: str, protocol: str,
                   num_samples: int) -> None:
        """Print one table (rows: cameras + all) to the log.

        Args:
            table (dict): The output of :meth:`_reduce`.
            kind (str): Ground-truth kind.
            subset (str): 'full', 'dynamic' or 'moving_objects'.
            protocol (str): One of :data:`PROTOCOLS`.
            num_samples (int): Samples in the subset.
        """
        lines = [['camera', *TABLE_HEADERS, 'images']]
        for row, values in table['rows'].items():
            lines.append([
                row, *(f'{values[name]:.3f}' for name in DEPTH_METRICS),
                str(table['num_images'][row])
            ])
        scaling = 'median scaling' if protocol == 'median' else 'scale-aware'
        gt = '' if kind == 'lidar' else f'{kind} GT, '
        title = f' depth {subset}, {gt}{scaling}, {num_samples} samples '
        print_log('\n' + AsciiTable(lines, title).table, logger='current')
