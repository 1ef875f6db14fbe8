"""Glue between the BEV encoder and an mmdet3d 3D detection head.

Joint detection (docs/design.md "BEV encoders") reuses mmdet3d's ``CenterHead``
(``SeparateHead``, ``CenterPointBBoxCoder``, mmdet's ``GaussianFocalLoss`` and
``L1Loss``) unchanged on the encoder's BEV. Only three things are done here:

- :func:`fit_det_head` states the head's grid from the encoder's: the BEV
  is CenterHead's heatmap (row ``i`` along LiDAR +y, column ``j`` along
  +x, the layout of both), so ``grid_size / out_size_factor`` must be the
  BEV shape, ``voxel_size * out_size_factor`` its cell and
  ``point_cloud_range`` its extent. Values a config leaves out are filled
  in; values it gives must agree, or it is an error at build time.
- :func:`det_neck_grid`: a neck between BEV and head (e.g. ``SECONDFPN``
  upsampling the BEV) gives the head its grid: the same ``pc_range`` in
  finer cells.
- :func:`check_det_classes`: the tasks' class names must be distinct
  classes of the dataset.
- :func:`det_loss_terms`: the head's ``task{i}.loss_x`` terms become
  ``loss_det_x`` (summed over the tasks) times a weight.

:func:`build_det_modules`, :func:`det_losses`, :func:`set_box_type` and
:func:`init_heatmap_prior` are what the detector calls.
"""
import copy
import math
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmdet3d.structures import LiDARInstance3DBoxes
from mmdet3d.structures.det3d_data_sample import SampleList
from mmdet3d.utils import OptConfigType
from mmengine.structures import InstanceData
from torch import Tensor, nn

# Keys of each CenterHead sub-config that describe the grid. ``xy`` compares
# the (x, y) entries only (the BEV has no height axis).
GRID_KEYS = {
    'train_cfg':
    ('grid_size', 'voxel_size', 'point_cloud_range', 'out_size_factor'),
    'test_cfg': ('voxel_size', 'pc_range', 'out_size_factor'),
    'bbox_coder': ('voxel_size', 'pc_range', 'out_size_factor'),
}


def bev_grid(bev_shape: Sequence[int],
             pc_range: Sequence[float],
             out_size_factor: int = 1) -> Dict[str, list]:
    """CenterHead's grid description of a BEV map.

    Args:
        bev_shape (Sequence[int]): ``(Hb, Wb)``.
        pc_range (Sequence[float]): ``[x0, y0, z0, x1, y1, z1]`` of the BEV
            in metres, LiDAR frame.
        out_size_factor (int): CenterHead's voxel-to-heatmap stride; only
            the products with ``voxel_size`` matter. Defaults to 1.

    Returns:
        dict[str, list]: ``grid_size`` ``[Wb * s, Hb * s, 1]``,
        ``voxel_size`` ``[dx / s, dy / s, z1 - z0]``, ``point_cloud_range``
        (the 6 values) and ``pc_range`` ``[x0, y0]`` (the bbox coder's).
    """
    bev_h, bev_w = bev_shape
    x0, y0, z0, x1, y1, z1 = (float(v) for v in pc_range)
    s = out_size_factor
    return dict(
        grid_size=[bev_w * s, bev_h * s, 1],
        voxel_size=[(x1 - x0) / bev_w / s, (y1 - y0) / bev_h / s, z1 - z0],
        point_cloud_range=[x0, y0, z0, x1, y1, z1],
        pc_range=[x0, y0])


def _xy(key: str, value: Sequence[float]) -> List[float]:
    """The entries of a grid value that the BEV fixes."""
    if key == 'point_cloud_range':
        return [value[0], value[1], value[3], value[4]]
    return [float(v) for v in value[:2]]


def _agree(key: str, given, expected) -> bool:
    if key == 'out_size_factor':
        return given == expected
    try:
        given = _xy(key, given)
    except (TypeError, IndexError):
        return False
    return all(
        math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)
        for a, b in zip(given, _xy(key, expected)))


def _show(value):
    """A config value as it reads in the config."""
    return value if isinstance(value, (int, float)) else list(value)


def _out_size_factor(cfg: dict) -> int:
    """The one ``out_size_factor`` the sub-configs give (default 1)."""
    given = {
        part: cfg[part]['out_size_factor']
        for part in GRID_KEYS
        if isinstance(cfg.get(part), dict) and 'out_size_factor' in cfg[part]
    }
    values = set(given.values())
    if len(values) > 1:
        stated = ', '.join(f'det_head.{part}.out_size_factor={value}'
                           for part, value in given.items())
        raise ValueError(f'BEVScope: {stated} differ; give one stride')
    return values.pop() if values else 1


def fit_det_head(cfg: dict, in_channels: int, bev_shape: Sequence[int],
                 pc_range: Sequence[float]) -> dict:
    """A CenterHead config on the encoder's BEV grid.

    Fills ``in_channels`` and every grid key of ``train_cfg`` and
    ``bbox_coder`` (and of ``test_cfg`` where it has one) that the config
    leaves out; checks those it gives, and that the bbox coder's
    ``max_num`` top-k candidates fit into the heatmap's cells.

    Args:
        cfg (dict): The ``det_head`` config (``CenterHead`` with
            ``train_cfg``, ``test_cfg`` and ``bbox_coder``).
        in_channels (int): Channels of the BEV (the encoder's
            ``out_channels``).
        bev_shape (Sequence[int]): ``(Hb, Wb)`` of the encoder.
        pc_range (Sequence[float]): The encoder's
            ``[x0, y0, z0, x1, y1, z1]``.

    Returns:
        dict: A new config.

    Raises:
        ValueError: A given value disagrees with the BEV, naming the key,
            the value and the encoder's.
    """
    cfg = copy.deepcopy(dict(cfg))
    given = cfg.setdefault('in_channels', in_channels)
    if given != in_channels:
        raise ValueError(f'BEVScope: det_head.in_channels={given}, but the '
                         f'BEV encoder gives {in_channels} channels (leave '
                         f'it out to take the encoder\'s)')
    s = _out_size_factor(cfg)
    expected = dict(bev_grid(bev_shape, pc_range, s), out_size_factor=s)
    where = (f'the BEV encoder\'s grid ({bev_shape[0]}x{bev_shape[1]} '
             f'cells over x [{pc_range[0]}, {pc_range[3]}], y '
             f'[{pc_range[1]}, {pc_range[4]}] m)')
    for part, keys in GRID_KEYS.items():
        if part == 'test_cfg' and cfg.get(part) is None:
            continue
        sub = cfg[part] = dict(cfg.get(part) or {})
        for key in keys:
            want = expected[key]
            if part == 'bbox_coder' and key == 'voxel_size':
                want = want[:2]
            if key not in sub:
                if part != 'test_cfg':  # CenterHead reads none of these
                    sub[key] = want
            elif not _agree(key, sub[key], want):
                raise ValueError(
                    f'BEVScope: det_head.{part}.{key}={_show(sub[key])} '
                    f'disagrees with {where}: it must be {want} at '
                    f'out_size_factor {s} (leave it out to derive it)')
    cells = bev_shape[0] * bev_shape[1]
    max_num = cfg['bbox_coder'].get('max_num', 100)  # the coder's default
    if max_num > cells:
        raise ValueError(f'BEVScope: det_head.bbox_coder.max_num={max_num} '
                         f'candidates per task exceed the {cells} cells of '
                         f'{where}; set max_num <= {cells}')
    return cfg


def det_neck_grid(neck: nn.Module, channels: int,
                  bev_shape: Sequence[int]) -> Tuple[int, Tuple[int, int]]:
    """Channels and grid a detection neck makes of the BEV.

    One forward pass of a zero BEV (eval mode, no gradient) reads the
    output's shape. The output must cover the BEV's extent in cells ``s``
    times finer on both axes (``s`` a positive integer: a deconvolution of
    stride ``s``, or 1), so that its cells subdivide the BEV's.

    Args:
        neck (nn.Module): Takes ``[bev]``, returns a list of one map.
        channels (int): Channels of the BEV.
        bev_shape (Sequence[int]): ``(Hb, Wb)``.

    Returns:
        tuple: ``(channels, (H, W))`` of the neck's output.

    Raises:
        ValueError: The neck returns other than one map, or one whose
            grid is not the BEV's times one integer.
    """
    bev_h, bev_w = bev_shape
    training = neck.training
    neck.eval()
    with torch.no_grad():
        out = neck([torch.zeros(1, channels, bev_h, bev_w)])
    neck.train(training)
    if not isinstance(out, (list, tuple)) or len(out) != 1:
        got = len(out) if isinstance(out, (list, tuple)) else 1
        raise ValueError(f'BEVScope: det_neck must return a list of one map '
                         f'for the det_head, got {type(out).__name__} of '
                         f'{got}')
    out_h, out_w = out[0].shape[-2:]
    stride = out_h // bev_h
    if stride < 1 or (out_h, out_w) != (bev_h * stride, bev_w * stride):
        raise ValueError(f'BEVScope: det_neck turns the {bev_h}x{bev_w} BEV '
                         f'into {out_h}x{out_w}, not the BEV times one '
                         f'integer factor on both axes')
    return out[0].shape[1], (out_h, out_w)


def det_class_names(cfg: dict) -> List[str]:
    """Class names of a CenterHead config, flattened over its tasks."""
    return [
        name for task in cfg.get('tasks', [])
        for name in task.get('class_names', [])
    ]


def check_det_classes(cfg: dict, dataset_classes: Sequence[str]) -> None:
    """Raise unless the head's class names are distinct dataset classes.

    Args:
        cfg (dict): The ``det_head`` config.
        dataset_classes (Sequence[str]): Classes the dataset knows.

    Raises:
        ValueError: Naming the unknown or repeated names.
    """
    names = det_class_names(cfg)
    if not names:
        raise ValueError('BEVScope: det_head has no tasks with class_names')
    unknown = [n for n in names if n not in dataset_classes]
    if unknown:
        raise ValueError(f'BEVScope: det_head class names {unknown} are not '
                         f'classes of the dataset {list(dataset_classes)}')
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f'BEVScope: det_head class names {repeated} appear '
                         f'in more than one task')


def det_loss_terms(losses: Dict[str, Tensor],
                   weight: float = 1.0) -> Dict[str, Tensor]:
    """The head's losses as ``loss_det_*`` terms, times ``weight``.

    ``task0.loss_heatmap``, ``task1.loss_heatmap`` ... become one
    ``loss_det_heatmap`` (their sum, as mmengine would add them), so the
    log has one line per kind of term whatever the number of tasks.

    Args:
        losses (dict[str, Tensor]): Output of the head's ``loss``.
        weight (float): Factor of every term. Defaults to 1.0.

    Returns:
        dict[str, Tensor]: ``loss_det_<kind>`` terms.
    """
    out: Dict[str, Tensor] = {}
    for key, value in losses.items():
        kind = key.rsplit('.', 1)[-1]
        kind = kind[len('loss_'):] if kind.startswith('loss_') else kind
        name = f'loss_det_{kind}'
        out[name] = out[name] + value if name in out else value
    return {k: v * weight for k, v in out.items()}


def build_det_modules(
    det_head: OptConfigType, det_neck: OptConfigType,
    bev_encoder: Optional[nn.Module], train_depth: bool,
    dataset_classes: Sequence[str]
) -> Tuple[Optional[nn.Module], Optional[nn.Module]]:
    """Build the detection head (and neck) on the encoder's BEV grid.

    The neck is built before the head (its output gives the head's grid).

    Args:
        det_head (dict, optional): The head config (:func:`fit_det_head`).
        det_neck (dict, optional): A neck between the BEV and the head.
        bev_encoder (nn.Module, optional): The BEV encoder
            (``out_channels``, ``bev_shape``, ``pc_range``).
        train_depth (bool): Whether the depth losses are trained (False
            needs a head).
        dataset_classes (Sequence[str]): Classes the dataset knows.

    Returns:
        tuple: ``(head, neck)``, either None where not configured.
    """
    if det_head is None:
        if det_neck is not None:
            raise ValueError('BEVScope: det_neck feeds a det_head; none '
                             'is given')
        if not train_depth:
            raise ValueError('BEVScope: train_depth=False leaves nothing '
                             'to train without a det_head')
        return None, None
    if bev_encoder is None:
        raise ValueError('BEVScope: det_head reads the BEV feature; it '
                         'needs a bev_encoder')
    check_det_classes(det_head, dataset_classes)
    channels, grid = bev_encoder.out_channels, bev_encoder.bev_shape
    neck = None
    if det_neck is not None:
        neck = MODELS.build(det_neck)
        channels, grid = det_neck_grid(neck, channels, grid)
    head = MODELS.build(
        fit_det_head(det_head, channels, grid, bev_encoder.pc_range))
    return head, neck


def det_feats(neck: Optional[nn.Module], bev: Tensor) -> List[Tensor]:
    """The detection head's input: ``[bev]`` or the neck's output.

    Args:
        neck (nn.Module, optional): The neck between BEV and head.
        bev (Tensor): (B, C, Hb, Wb) BEV feature.

    Returns:
        list[Tensor]: One map, (B, C', Hd, Wd).
    """
    return [bev] if neck is None else list(neck([bev]))


def det_losses(head: nn.Module,
               neck: Optional[nn.Module],
               bev: Tensor,
               data_samples: SampleList,
               weight: float = 1.0) -> Dict[str, Tensor]:
    """``loss_det_*`` of the boxes in ``gt_instances_3d``.

    Args:
        head (nn.Module): The detection head.
        neck (nn.Module, optional): The neck between BEV and head.
        bev (Tensor): (B, C, Hb, Wb) BEV feature.
        data_samples (list[Det3DDataSample]): With ``gt_instances_3d``
            (``bboxes_3d`` LiDAR boxes with velocity, ``labels_3d``).
        weight (float): Factor of every term. Defaults to 1.0.

    Returns:
        dict[str, Tensor]: ``loss_det_heatmap``, ``loss_det_bbox`` (for
        CenterHead), times ``weight``.
    """
    for ds in data_samples:
        gt = ds.get('gt_instances_3d', InstanceData())
        if 'bboxes_3d' not in gt or 'labels_3d' not in gt:
            raise ValueError(
                f'BEVScope: sample {ds.metainfo.get("token")} has no '
                f'gt_instances_3d boxes for the det_head; put '
                f'LoadAnnotations3D in the train pipeline')
    return det_loss_terms(
        head.loss(det_feats(neck, bev), data_samples), weight)


def set_box_type(data_samples: SampleList) -> None:
    """Give samples without a ``box_type_3d`` the LiDAR boxes' type (the
    head's ``predict`` reads it)."""
    for ds in data_samples:
        if 'box_type_3d' not in ds.metainfo:
            ds.set_metainfo(dict(box_type_3d=LiDARInstance3DBoxes))


def init_heatmap_prior(det_head: nn.Module) -> None:
    """Set the focal-loss prior of every heatmap branch of a head.

    mmengine initialises a module's children that have ``init_weights``;
    mmdet3d 1.4's ``CenterHead`` keeps its ``SeparateHead`` s in a torch
    ``nn.ModuleList``, which has none, so ``SeparateHead.init_weights``
    never runs (mmdetection3d issue #1554) and the heatmap logits start at
    p = 0.5 everywhere. Only the prior of CenterNet is applied here: the
    last heatmap layer's bias set to ``init_bias`` (-2.19, p = 0.1), not
    the Kaiming fan-out init ``SeparateHead`` would also apply, which gives
    its 1-2 channel output layers logits of std ~6 (the untrained heatmap
    loss: docs/detection.md).

    Args:
        det_head (nn.Module): A head whose branches have ``heatmap`` (an
            ``nn.Sequential``) and ``init_bias``.
    """
    for module in det_head.modules():
        heatmap = getattr(module, 'heatmap', None)
        if isinstance(heatmap, nn.Sequential) and hasattr(module, 'init_bias'):
            nn.init.constant_(heatmap[-1].bias, module.init_bias)


__all__ = [
    'bev_grid', 'fit_det_head', 'det_neck_grid', 'det_class_names',
    'check_det_classes', 'det_loss_terms', 'build_det_modules', 'det_feats',
    'det_losses', 'set_box_type', 'init_heatmap_prior'
]
