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

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from mmdet3d.registry import DATASETS, MODELS  # noqa: E402
from mmengine.config import DictAction  # noqa: E402
from mmengine.registry import init_default_scope  # noqa: E402
from mmengine.runner import load_checkpoint  # noqa: E402

from projects.bevscope import benchmarks  # noqa: E402
from projects.bevscope.utils import load_config  # noqa: E402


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


def main() -> None:
    """Scan the scales and print one table per spatial mode."""
    args = parse_args()
    options = dict(args.cfg_options)
    if args.data_root:
        options['train_dataloader.dataset.data_root'] = args.data_root
    cfg = load_config(args.config, options)
    init_default_scope('mmdet3d')
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    indices = benchmarks.scan_indices(len(dataset), args.samples)
    if args.checkpoint:
        model = MODELS.build(cfg.model)
        load_checkpoint(model, args.checkpoint, map_location='cpu')
        # train mode as in training (BatchNorm on the batch); no update
        model.train()
        np.random.seed(args.seed)
        print(benchmarks.scan_checkpoint(model, dataset, indices, args.scales))
        return
    for text in benchmarks.scan_modes(cfg.model, dataset, indices, args.scales,
                                      args.seed):
        print(text + '\n', flush=True)


if __name__ == '__main__':
    main()
