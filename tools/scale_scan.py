"""BEVScope's losses against the metric scale, at true depth and true pose.

    python tools/scale_scan.py configs/bevscope_bevformer_synthetic.py \\
        --data-root data/nuscenes-synthetic-v1/ --samples 8

Every depth and every camera translation between frames is multiplied by k
(a world k times the size): the temporal reprojection cannot see k, only
the spatial views (metric extrinsics) can. For each ``spatial_mode`` the
tool puts the synthetic world's dense true depth and true camera poses in
place of the networks' outputs, evaluates every loss term of
``BEVScope.loss`` on the training pipeline's samples (colour jitter as
configured) and prints their mean over the samples and the total's ratio
to k = 1. Needs a synthetic world (dense depth beside the images).
"""
import argparse
import os.path as osp
import sys
from typing import Dict, List, Optional

import numpy as np
import torch
import torch.nn.functional as F

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from mmdet3d.registry import DATASETS, MODELS  # noqa: E402
from mmengine.config import DictAction  # noqa: E402
from mmengine.dataset import pseudo_collate  # noqa: E402
from mmengine.registry import init_default_scope  # noqa: E402
from mmengine.runner import load_checkpoint  # noqa: E402

from projects.bevscope.synthetic import load_dense_depth  # noqa: E402
from projects.bevscope.utils import load_config  # noqa: E402

MODES = ('separate', 'min')


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config')
    parser.add_argument(
        '--data-root', help='the synthetic world (defaults to the config\'s)')
    parser.add_argument('--samples', type=int, default=8)
    parser.add_argument(
        '--scales', type=float, nargs='+', default=[0.25, 0.5, 1.0, 2.0])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument(
        '--checkpoint',
        help='also score a trained model: its depth and pose times k, and '
        'its depth with the true pose, beside the truth (the config\'s '
        'spatial_mode only)')
    parser.add_argument(
        '--cfg-options',
        nargs='+',
        action=DictAction,
        default={},
        help='override config entries, xxx=yyy')
    return parser.parse_args()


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


def main() -> None:
    """Scan the scales and print one table per spatial mode."""
    args = parse_args()
    options = dict(args.cfg_options)
    if args.data_root:
        options['train_dataloader.dataset.data_root'] = args.data_root
    cfg = load_config(args.config, options)
    init_default_scope('mmdet3d')
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    count = min(args.samples, len(dataset))
    indices = np.linspace(0, len(dataset) - 1, count).round().astype(int)
    if args.checkpoint:
        model = MODELS.build(cfg.model)
        load_checkpoint(model, args.checkpoint, map_location='cpu')
        # train mode as in training (BatchNorm on the batch); no update
        model.train()
        np.random.seed(args.seed)
        print(scan_checkpoint(model, dataset, indices, args.scales))
        return
    for mode in MODES:
        # built, never initialised: no network output is used
        model = MODELS.build(dict(cfg.model, spatial_mode=mode)).eval()
        np.random.seed(args.seed)  # the same jitter draws in both modes
        sums = {k: {} for k in args.scales}
        for index in indices:
            world = true_geometry(dataset, int(index), model)
            for k in args.scales:
                for key, value in losses_at_scale(model, world, k).items():
                    sums[k][key] = sums[k].get(key, 0.0) + value / count
        print(table(mode, args.scales, sums) + '\n', flush=True)


if __name__ == '__main__':
    main()
