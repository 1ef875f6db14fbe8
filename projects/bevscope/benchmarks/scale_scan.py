"""BEVScope's losses against the metric scale, at true depth and true pose.

Every depth and every camera translation between frames is multiplied by k
(a world k times the size): the temporal reprojection cannot see k, only
the spatial views (metric extrinsics) can. :func:`true_geometry` is a
training sample of the synthetic world with its dense true depth and true
camera motions; :func:`losses_at_scale` evaluates every depth term of
``BEVScope`` on it, scaled by k; :func:`scan_modes` and
:func:`scan_checkpoint` tabulate the means over samples (docs/losses.md;
``tools/scale_scan.py``).
"""
import os.path as osp
from typing import Dict, Iterator, List, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.dataset import pseudo_collate

from ..synthetic import load_dense_depth

#: The ``spatial_mode`` of each scan of the truth.
MODES = ('separate', 'min')


def true_geometry(dataset, index: int, model) -> dict:
    """A preprocessed training sample with its true depth and motions."""
    data = pseudo_collate([dataset[index]])
    inputs = model.data_preprocessor(data, True)['inputs']
    info = dataset.get_data_info(index)
    root = dataset.data_root
    depth = []
    for cam in model.cam_names:
        path = osp.relpath(info['images'][cam]['img_path'], root)
        dense = torch.from_numpy(load_dense_depth(root, path))
        dense = F.interpolate(
            dense[None, None], inputs['imgs'].shape[-2:],
            mode='nearest-exact')[0]
        depth.append(dense.masked_fill(dense <= 0, float('inf')))
    frame_ids = model.frame_ids(inputs, data['data_samples'])
    motions = {
        t: model.ego_motion(inputs, t)
        for t in range(1, len(frame_ids))
    }
    return dict(
        inputs=inputs,
        data_samples=data['data_samples'],
        frame_ids=frame_ids,
        depth=torch.stack(depth)[None],
        motions=motions)


@torch.no_grad()
def losses_at_scale(model,
                    world: dict,
                    k: float,
                    disps: Optional[List[torch.Tensor]] = None,
                    motions: Optional[dict] = None) -> Dict[str, float]:
    """Every loss term with depth and camera translations times k.

    Args:
        model (BEVScope): The model (its losses; its weights only if
            ``disps`` or ``motions`` come from it).
        world (dict): :func:`true_geometry`.
        k (float): The scale.
        disps (list[Tensor], optional): Disparities per scale to use
            instead of the true depth (e.g. a trained model's).
        motions (dict, optional): ``T_src_from_tgt`` per frame to use
            instead of the true motions.
    """
    inputs = world['inputs']
    cam2img = inputs['cam2img'][:, :, 0]
    scaled = {}
    for t, m in (motions or world['motions']).items():
        scaled[t] = m.clone()
        scaled[t][..., :3, 3] *= k
    if disps is None:
        depths = [world['depth']]
    else:
        depths = [model.to_depth(d, cam2img) for d in disps]
    disps = [model.metric_to_disp(k * d, cam2img) for d in depths]
    losses = model.depth_losses(inputs, world['frame_ids'], disps, scaled)
    return {key: float(value) for key, value in losses.items()}


@torch.no_grad()
def predicted_geometry(model, world: dict) -> dict:
    """A trained model's disparities (every scale) and motions."""
    inputs = world['inputs']
    disps = model(inputs, world['data_samples'], mode='tensor')['disp']
    imgs, cam2ego = inputs['imgs'], inputs['cam2ego'][:, :, 0]
    frame_ids = world['frame_ids']
    motions = {
        t:
        model.pose_net(imgs[:, :, 0], imgs[:, :, t], frame_ids[t],
                       cam2ego)['cam_T_cam']
        for t in range(1, len(frame_ids))
    }
    return dict(disps=disps, motions=motions)


def table(mode: str, scales: List[float], rows: Dict[float,
                                                     Dict[str, float]]) -> str:
    """A Markdown table of one mode: terms, total, total / total(k=1)."""
    keys = sorted({key for row in rows.values() for key in row})
    total = {k: sum(rows[k].values()) for k in scales}
    ref = total.get(1.0)
    head = ['k'] + keys + ['total', 'total / total(1)']
    lines = [
        f'spatial_mode={mode!r}', '| ' + ' | '.join(head) + ' |',
        '|' + '---|' * len(head)
    ]
    for k in scales:
        ratio = f'{total[k] / ref:.3f}' if ref else '-'
        cells = [f'{k:g}'] + [f'{rows[k].get(key, 0.0):.4g}' for key in keys]
        lines.append('| ' + ' | '.join(cells + [f'{total[k]:.4g}', ratio]) +
                     ' |')
    return '\n'.join(lines)


def scan_checkpoint(model, dataset, indices, scales) -> str:
    """Tables of the loss at the truth and around the trained model."""
    rows = {}  # (what, k) -> term -> mean over samples
    pose = {
        'translation error (m)': 0.0,
        'rotation error (deg)': 0.0,
        '|t| predicted / true': 0.0
    }
    for index in indices:
        world = true_geometry(dataset, int(index), model)
        pred = predicted_geometry(model, world)
        for key, value in pose_errors(pred['motions'],
                                      world['motions']).items():
            pose[key] += value / len(indices)
        runs = {'true depth, true pose': {}}
        runs['model depth, model pose'] = pred
        runs['model depth, true pose'] = dict(disps=pred['disps'])
        for what, given in runs.items():
            for k in scales:
                if what == 'model depth, true pose' and k != 1.0:
                    continue
                for key, value in losses_at_scale(model, world, k,
                                                  **given).items():
                    row = rows.setdefault((what, k), {})
                    row[key] = row.get(key, 0.0) + value / len(indices)
    keys = sorted({key for row in rows.values() for key in row})
    head = ['depth and pose', 'k'] + keys + ['total']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for (what, k), row in rows.items():
        cells = [what, f'{k:g}'] + [f'{row.get(key, 0.0):.4g}' for key in keys]
        lines.append('| ' + ' | '.join(cells + [f'{sum(row.values()):.4g}']) +
                     ' |')
    lines += [
        '', 'the pose net against the true camera motions (mean over '
        'cameras, frames and samples):', ''
    ]
    lines += [f'- {key}: {value:.4g}' for key, value in pose.items()]
    return '\n'.join(lines)


def pose_errors(pred: dict, true: dict) -> Dict[str, float]:
    """Mean translation and rotation error of predicted camera motions."""
    t_err, r_err, ratio = [], [], []
    for t, m in true.items():
        p = pred[t]
        t_err.append((p[..., :3, 3] - m[..., :3, 3]).norm(dim=-1))
        rel = p[..., :3, :3].transpose(-1, -2) @ m[..., :3, :3]
        cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
        r_err.append(torch.rad2deg(torch.acos(cos)))
        ratio.append(p[..., :3, 3].norm(dim=-1) /
                     m[..., :3, 3].norm(dim=-1).clamp_min(1e-6))
    return {
        'translation error (m)': float(torch.cat(t_err, -1).mean()),
        'rotation error (deg)': float(torch.cat(r_err, -1).mean()),
        '|t| predicted / true': float(torch.cat(ratio, -1).mean())
    }


def scan_indices(size: int, samples: int) -> np.ndarray:
    """``samples`` dataset indices spread evenly over ``range(size)``,
    the first and the last included (all where ``samples >= size``)."""
    count = min(samples, size)
    return np.linspace(0, size - 1, count).round().astype(int)


def scan_modes(model_cfg: dict, dataset, indices: Sequence[int],
               scales: List[float], seed: int) -> Iterator[str]:
    """The table of each ``spatial_mode`` of :data:`MODES`, at the truth.

    Args:
        model_cfg (dict): The config's ``model``; built per mode, never
            initialised (no network output is used).
        dataset: The training dataset of a synthetic world.
        indices (Sequence[int]): The samples (:func:`scan_indices`).
        scales (list[float]): The k to scan.
        seed (int): numpy's seed before each mode: the same colour jitter
            draws in both.

    Yields:
        str: :func:`table` of one mode, as soon as it is computed.
    """
    count = len(indices)
    for mode in MODES:
        model = MODELS.build(dict(model_cfg, spatial_mode=mode)).eval()
        np.random.seed(seed)
        sums = {k: {} for k in scales}
        for index in indices:
            world = true_geometry(dataset, int(index), model)
            for k in scales:
                for key, value in losses_at_scale(model, world, k).items():
                    sums[k][key] = sums[k].get(key, 0.0) + value / count
        yield table(mode, scales, sums)
