"""Inference cost of the detection head of a joint checkpoint, on real data.

    python tools/det_cost.py CONFIG CHECKPOINT [--samples 8] [--rounds 5]
                             [--threads 1] [--clock cpu] [--out F.json]

Loads the checkpoint of a joint (``det_head``) config and, on the first
``--samples`` samples of its test split, times ``predict`` twice in
interleaved rounds (``projects.bevscope.benchmarks.timed_pair``): with the
detection head (decoding and NMS included) and with the head switched off
on the same model, weights and batch (depth only). It prints the medians,
their ratio, and how many candidates per sample reach the head's NMS
(``bbox_coder.max_num`` top-k per task, then the score threshold): the
cost that grows when an untrained head scores everything near the
threshold.
"""
import argparse
import json
import os.path as osp
import statistics
import sys

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

# isort: off
import projects.bevscope  # noqa: E402,F401 (first: its warning filters)
import torch  # noqa: E402
from mmdet3d.registry import DATASETS, MODELS  # noqa: E402
from mmengine.dataset import pseudo_collate  # noqa: E402
from mmengine.registry import init_default_scope  # noqa: E402
from mmengine.runner import load_checkpoint  # noqa: E402

from projects.bevscope.benchmarks import timed_pair  # noqa: E402
from projects.bevscope.utils import load_config  # noqa: E402
# isort: on


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config', help='a joint (det_head) config')
    parser.add_argument('checkpoint', help='its checkpoint')
    parser.add_argument(
        '--samples', type=int, default=8, help='test samples (default 8)')
    parser.add_argument(
        '--rounds', type=int, default=5, help='timed rounds (default 5)')
    parser.add_argument(
        '--threads', type=int, default=1, help='torch threads (default 1)')
    parser.add_argument(
        '--clock',
        choices=('cpu', 'wall'),
        default='cpu',
        help='process CPU time (default) or wall time')
    parser.add_argument('--out', help='also write the figures as JSON')
    return parser.parse_args(argv)


def candidates(model, batch) -> int:
    """Candidates that pass the score threshold, summed over the tasks (the
    boxes the head's NMS sees), for one batch."""
    head = model.det_head
    data = model.data_preprocessor(batch, False)
    with torch.no_grad():
        bev = model(data['inputs'], data['data_samples'], mode='tensor')['bev']
        outs = head(model.det_feats(bev))
    coder = head.bbox_coder
    total = 0
    for task in outs:
        scores = task[0]['heatmap'].sigmoid().flatten(1)
        top = scores.topk(min(coder.max_num, scores.shape[1]), dim=1).values
        total += int((top > coder.score_threshold).sum())
    return total


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    if cfg.model.get('det_head') is None:
        sys.exit(f'det_cost: {args.config} has no det_head')
    model = MODELS.build(cfg.model)
    load_checkpoint(model, args.checkpoint, map_location='cpu')
    model.eval()
    dataset = DATASETS.build(cfg.test_dataloader.dataset)
    n = min(args.samples, len(dataset))
    batches = [pseudo_collate([dataset[i]]) for i in range(n)]
    head = model.det_head

    def run(with_head: bool):

        def fn():
            model.det_head = head if with_head else None
            try:
                with torch.no_grad():
                    for batch in batches:
                        model.test_step(batch)
            finally:
                model.det_head = head

        return fn

    joint, depth = timed_pair(
        run(True), run(False), args.rounds, 'cpu', clock=args.clock)
    counts = [candidates(model, b) for b in batches]
    result = dict(
        config=args.config,
        checkpoint=args.checkpoint,
        samples=n,
        threads=args.threads,
        clock=args.clock,
        joint_s=joint / n,
        depth_s=depth / n,
        ratio=joint / depth,
        nms_candidates=statistics.median(counts))
    print(f'{n} samples, {args.threads} thread(s), {args.clock} time per '
          f'sample: joint {result["joint_s"]:.3f} s, depth only '
          f'{result["depth_s"]:.3f} s, x{result["ratio"]:.2f}; candidates '
          f'reaching NMS per sample (median) {result["nms_candidates"]:g}')
    if args.out:
        with open(args.out, 'w') as f:
            json.dump(result, f, indent=1)


if __name__ == '__main__':
    main()
