"""Samples per second of a config's dataloader at several input sizes.

    python tools/benchmark_dataloader.py configs/bevscope_bevformer.py \
        --sizes 352x640 --workers 0 1 2

For each input size (the ``size`` of every ``SurroundResizeCrop`` in the
pipeline; ``config`` keeps the config's own) and worker count, the loader is
built afresh with an endless sampler, the first batch (worker start-up) is
discarded and the next ``--batches`` are timed.
"""
import argparse
import copy
import os.path as osp
import sys
import time
from typing import List, Tuple

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:  # so that custom_imports finds projects.bevscope
    sys.path.insert(0, ROOT)

from mmengine.config import Config, DictAction  # noqa: E402
from mmengine.logging import MMLogger  # noqa: E402
from mmengine.registry import init_default_scope  # noqa: E402
from mmengine.runner import Runner  # noqa: E402

from projects.bevscope.utils import load_config  # noqa: E402


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config', help='config with the dataloaders')
    parser.add_argument(
        '--split',
        default='train',
        choices=['train', 'val', 'test'],
        help='which dataloader')
    parser.add_argument(
        '--sizes',
        nargs='+',
        default=['config', '352x640'],
        help='HxW input sizes, or "config" for the config\'s own')
    parser.add_argument('--workers', nargs='+', type=int, default=[0, 1, 2])
    parser.add_argument('--batches', type=int, default=20)
    parser.add_argument('--batch-size', type=int, help='default: config')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction)
    return parser.parse_args()


def set_size(pipeline: List[dict], size: Tuple[int, int]) -> int:
    """Set the output size of every SurroundResizeCrop; return how many."""
    steps = [t for t in pipeline if t['type'] == 'SurroundResizeCrop']
    for step in steps:
        step['size'] = size
    return len(steps)


def measure(loader_cfg: dict, batches: int) -> Tuple[float, float, tuple]:
    """Samples/s over ``batches`` batches after the first one.

    Args:
        loader_cfg (dict): Dataloader config.
        batches (int): Number of timed batches.

    Returns:
        tuple[float, float, tuple]: Samples per second, this process's CPU
        milliseconds per sample (all the loading when there are no
        workers) and the (N, T, 3, H, W) shape of one sample.
    """
    loader = Runner.build_dataloader(loader_cfg)
    it = iter(loader)
    first = next(it)
    count, start, cpu = 0, time.perf_counter(), time.process_time()
    for _ in range(batches):
        count += len(next(it)['data_samples'])
    elapsed = time.perf_counter() - start
    cpu_ms = (time.process_time() - cpu) * 1000 / count
    return count / elapsed, cpu_ms, tuple(first['inputs']['imgs'][0].shape)


def main() -> None:
    """Entry point."""
    args = parse_args()
    MMLogger.get_instance('benchmark_dataloader', log_level='WARNING')
    cfg: Config = load_config(args.config, args.cfg_options)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    base = copy.deepcopy(cfg[f'{args.split}_dataloader'])
    if args.batch_size:
        base['batch_size'] = args.batch_size
    rows = []
    for size in args.sizes:
        for workers in args.workers:
            loader_cfg = copy.deepcopy(base)
            if size != 'config':
                hw = tuple(int(x) for x in size.lower().split('x'))
                if not set_size(loader_cfg['dataset']['pipeline'], hw):
                    raise ValueError(f'{args.config}: no SurroundResizeCrop '
                                     f'in the {args.split} pipeline to set '
                                     f'size {size}')
            shuffle = loader_cfg.get('sampler', {}).get('shuffle', False)
            # an endless sampler: short splits do not restart the workers
            loader_cfg.update(
                num_workers=workers,
                persistent_workers=False,
                sampler=dict(type='InfiniteSampler', shuffle=shuffle))
            rate, cpu_ms, shape = measure(loader_cfg, args.batches)
            rows.append((f'{shape[-2]}x{shape[-1]}', workers, rate, cpu_ms))
            print(
                f'size {rows[-1][0]:>9}  workers {workers}  '
                f'{rate:7.2f} samples/s  {cpu_ms:7.1f} main-process CPU '
                f'ms/sample  (sample {shape})',
                flush=True)
    print('\n| input (HxW) | workers | samples/s | main-process CPU ms/sample '
          '|\n|---|---|---|---|')
    for size, workers, rate, cpu_ms in rows:
        print(f'| {size} | {workers} | {rate:.2f} | {cpu_ms:.0f} |')


if __name__ == '__main__':
    main()
