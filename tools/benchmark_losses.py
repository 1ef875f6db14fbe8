"""Time and peak memory of the full photometric loss on CPU.

    python tools/benchmark_losses.py --sizes 64x112 352x640

One setting = one input size x one loss (plain / adaptive) x one SSIM
(``one-pass``: BEVScope's SSIM, the five local means from one pooling over
stacked channels; ``five-pass``: the same SSIM with a separate pooling per
mean, everything else shared, the reference it replaces). Inputs: one
sample of N cameras (batch B*N), S temporal sources warped at 4 scales
(each at input resolution, requiring grad), validity masks, the S unwarped
sources for automasking and as ``sources_raw``.

Each setting runs in a fresh subprocess, which reports
* ``fwd`` / ``fwd+bwd``: wall time (ms), best and median of ``--repeats``
  runs after one warm-up run (on a shared machine the best is the
  intrinsic cost, the median what one gets);
* ``peak``: growth of the process's peak resident set (``ru_maxrss``) over
  the warm-up forward+backward, i.e. the memory the loss needs on top of
  its inputs (autograd's saved tensors, temporaries, the input gradients)
  at its worst moment. The worker runs with glibc's mmap threshold fixed
  at 64 KiB (``MALLOC_MMAP_THRESHOLD_``) so that freed tensors go back to
  the OS and the resident set follows the live tensors; with glibc's
  adaptive threshold the figure depends on the allocation history.
"""
import argparse
import json
import os
import os.path as osp
import resource
import statistics
import subprocess
import sys
import time
from typing import Dict, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from projects.bevscope.models import losses  # noqa: E402


class FivePassSSIM(losses.SSIM):
    """The same SSIM with a separate pooling per local mean."""

    def local_means(self, x: Tensor, y: Tensor) -> Tuple[Tensor, ...]:
        """mu_x, mu_y, E[x^2], E[y^2], E[xy] from five poolings."""
        x = F.pad(x, (1, 1, 1, 1), mode='reflect')
        y = F.pad(y, (1, 1, 1, 1), mode='reflect')
        return tuple(
            F.avg_pool2d(t, 3, stride=1) for t in (x, y, x * x, y * y, x * y))


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument(
        '--sizes',
        nargs='+',
        default=['64x112', '352x640'],
        help='HxW input sizes')
    parser.add_argument('--cameras', type=int, default=6)
    parser.add_argument('--sources', type=int, default=2)
    parser.add_argument('--scales', type=int, default=4)
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument(
        '--threads',
        type=int,
        default=None,
        help='torch threads (default: torch\'s choice)')
    parser.add_argument(
        '--worker',
        nargs=3,
        metavar=('SIZE', 'LOSS', 'SSIM'),
        help=argparse.SUPPRESS)
    return parser.parse_args()


def max_rss_mib() -> float:
    """Peak resident set of this process so far (Linux: KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def make_inputs(args: argparse.Namespace, h: int, w: int) -> Dict[str, object]:
    """Loss inputs for one sample: batch = cameras, in [0, 1]."""
    g = torch.Generator().manual_seed(0)
    b, s = args.cameras, args.sources
    target = torch.rand(b, 3, h, w, generator=g)
    raw = torch.rand(b, s, 3, h, w, generator=g)
    warped = [
        torch.rand(b, s, 3, h, w, generator=g).requires_grad_()
        for _ in range(args.scales)
    ]
    valid = [torch.rand(b, s, 1, h, w, generator=g) > 0.1 for _ in warped]
    return dict(
        target=target,
        warped=warped,
        valid=valid,
        identity=raw,
        sources_raw=raw)


def worker(args: argparse.Namespace) -> None:
    """Measure one setting and print it as one JSON line."""
    size, loss_name, ssim_name = args.worker
    h, w = (int(x) for x in size.lower().split('x'))
    if args.threads:
        torch.set_num_threads(args.threads)
    loss = (
        losses.AdaptivePhotometricLoss()
        if loss_name == 'adaptive' else losses.PhotometricLoss())
    if ssim_name == 'five-pass':
        loss.ssim = FivePassSSIM()
    inputs = make_inputs(args, h, w)
    if loss_name != 'adaptive':
        inputs.pop('sources_raw')

    def fwd() -> Tensor:
        return loss(**inputs)

    def fwd_bwd() -> None:
        fwd().backward()
        for x in inputs['warped']:
            x.grad = None

    before = max_rss_mib()
    fwd_bwd()
    peak = max_rss_mib() - before
    times = {}
    for name, fn in [('fwd', fwd), ('fwd+bwd', fwd_bwd)]:
        runs = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            fn()
            runs.append(1e3 * (time.perf_counter() - start))
        times[name] = [min(runs), statistics.median(runs)]
    print(
        json.dumps(
            dict(
                size=size,
                loss=loss_name,
                ssim=ssim_name,
                threads=torch.get_num_threads(),
                peak_mib=peak,
                **times)))


def ssim_agree() -> float:
    """Largest difference between the one- and five-pass SSIM."""
    g = torch.Generator().manual_seed(0)
    x, y = torch.rand(2, 2, 3, 17, 23, generator=g).unbind(0)
    return (losses.SSIM()(x, y) - FivePassSSIM()(x, y)).abs().max().item()


def main() -> None:
    """Run every setting in its own process and print a table."""
    args = parse_args()
    if args.worker:
        worker(args)
        return
    print(f'one-pass vs five-pass SSIM: max |diff| = {ssim_agree():.1e}')
    print(f'{args.cameras} cameras, {args.sources} sources, {args.scales} '
          f'scales; ms: best / median of {args.repeats}; peak = ru_maxrss '
          f'growth over one forward+backward, fresh process per row')
    print(f'{"size":>9} {"loss":>9} {"ssim":>10} {"thr":>3} '
          f'{"fwd ms":>15} {"fwd+bwd ms":>15} {"peak MiB":>9}')
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_='65536')
    passthrough = [
        '--cameras',
        str(args.cameras), '--sources',
        str(args.sources), '--scales',
        str(args.scales), '--repeats',
        str(args.repeats)
    ] + (['--threads', str(args.threads)] if args.threads else [])
    for size in args.sizes:
        for loss_name in ('plain', 'adaptive'):
            for ssim_name in ('one-pass', 'five-pass'):
                out = subprocess.run(
                    [
                        sys.executable, __file__, '--worker', size, loss_name,
                        ssim_name
                    ] + passthrough,
                    check=True,
                    capture_output=True,
                    text=True,
                    env=env).stdout
                row = json.loads(out.strip().splitlines()[-1])
                fwd, fwd_bwd = (' / '.join(f'{t:.0f}' for t in row[k])
                                for k in ('fwd', 'fwd+bwd'))
                print(
                    f'{size:>9} {loss_name:>9} {ssim_name:>10} '
                    f'{row["threads"]:>3} {fwd:>15} {fwd_bwd:>15} '
                    f'{row["peak_mib"]:>9.0f}',
                    flush=True)


if __name__ == '__main__':
    main()
