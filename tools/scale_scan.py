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
from typing import Dict, List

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

from projects.bevscope.models import geometry  # noqa: E402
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
    cam2global = inputs['ego2global'] @ inputs['cam2ego']
    frame_ids = model._frame_ids(inputs, data['data_samples'])
    motions = {
        t: geometry.inverse(cam2global[:, :, t]) @ cam2global[:, :, 0]
        for t in range(1, len(frame_ids))
    }
    return dict(
        inputs=inputs,
        frame_ids=frame_ids,
        depth=torch.stack(depth)[None],
        motions=motions)


@torch.no_grad()
def losses_at_scale(model, world: dict, k: float) -> Dict[str, float]:
    """Every loss term with depth and camera translations times k."""
    inputs = world['inputs']
    cam2img = inputs['cam2img'][:, :, 0]
    motions = {}
    for t, m in world['motions'].items():
        motions[t] = m.clone()
        motions[t][..., :3, 3] *= k
    depth = k * world['depth']
    if model.focal_scale is not None:
        depth = depth / model._focal_factor(cam2img)[..., None, None, None]
    disp = geometry.depth_to_disp(
        depth.clamp(model.min_depth, model.max_depth), model.min_depth,
        model.max_depth)
    src = model._photo_sources(inputs, world['frame_ids'], motions)
    losses = model._photometric(inputs, [disp], src)
    losses['loss_smooth'] = model._smoothness(inputs['imgs_raw'][:, :, 0],
                                              [disp])
    cam2ego = inputs['cam2ego'][:, :, 0]
    if model.pose_loss is not None:
        losses['loss_pose'] = torch.stack(
            [model.pose_loss(m, cam2ego) for m in motions.values()]).mean()
    if model.depth_cons_loss is not None:
        cap = model.max_depth
        if model.focal_scale is not None:
            cap = cap * model._focal_factor(cam2img)
        losses['loss_depth_cons'] = model.depth_cons_loss(
            model._to_depth(disp, cam2img),
            cam2img,
            cam2ego,
            ego2global=inputs['ego2global'][:, :, 0],
            max_depth=cap)
    return {key: float(value) for key, value in losses.items()}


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
