"""Time and peak memory of the full photometric loss on CPU.

    python tools/benchmark_losses.py --sizes 64x112 352x640

One setting = one input size x one loss (plain / adaptive) x one SSIM
(``one-pass``: BEVScope's SSIM, the five local means from one pooling over
stacked channels; ``five-pass``: the same SSIM with a separate pooling per
mean, everything else shared, the reference it replaces). Inputs: one
sample of N cameras (batch B*N), S temporal sources warped at 4 scales
(each at input resolution, requiring grad), validity masks, the S unwarped
sources for automasking and as ``sources_raw``.

Reported per setting:
* ``fwd`` / ``fwd+bwd``: wall time (ms), best and median of ``--repeats``
  runs after one warm-up run, the two SSIM variants alternating in one
  process (on a shared machine the best is the intrinsic cost, the median
  what one gets), and the median per-round ratio of the two;
* ``peak``: growth of the process's peak resident set (``ru_maxrss``) over
  one forward+backward, in a fresh process per variant, i.e. the memory
  the loss needs on top of its inputs (autograd's saved tensors,
  temporaries, the input gradients) at its worst moment. Workers run with
  glibc's mmap threshold fixed at 64 KiB (``MALLOC_MMAP_THRESHOLD_``) so
  that freed tensors go back to the OS and the resident set follows the
  live tensors; with glibc's adaptive threshold the figure depends on the
  allocation history.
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


SSIMS = {'one-pass': losses.SSIM, 'five-pass': FivePassSSIM}


def build(loss_name: str, ssim_name: str) -> losses.PhotometricLoss:
    """The loss to measure, with the SSIM variant swapped in."""
    loss = (
        losses.AdaptivePhotometricLoss()
        if loss_name == 'adaptive' else losses.PhotometricLoss())
    loss.ssim = SSIMS[ssim_name]()
    return loss


def worker(args: argparse.Namespace) -> None:
    """Measure one setting and print it as one JSON line.

    ``what`` is an SSIM variant (peak memory of one forward+backward of that
    variant, alone in this process) or ``time`` (both variants timed
    alternately in this process, so that a shared machine's load hits
    both alike).
    """
    size, loss_name, what = args.worker
    h, w = (int(x) for x in size.lower().split('x'))
    if args.threads:
        torch.set_num_threads(args.threads)
    inputs = make_inputs(args, h, w)
    if loss_name != 'adaptive':
        inputs.pop('sources_raw')

    def run(loss: losses.PhotometricLoss, backward: bool) -> float:
        start = time.perf_counter()
        value = loss(**inputs)
        if backward:
            value.backward()
            for x in inputs['warped']:
                x.grad = None
        return 1e3 * (time.perf_counter() - start)

    if what in SSIMS:
        loss = build(loss_name, what)
        before = max_rss_mib()
        run(loss, backward=True)
        print(json.dumps(dict(peak_mib=max_rss_mib() - before)))
        return
    variants = {name: build(loss_name, name) for name in SSIMS}
    runs = {(name, bwd): [] for name in variants for bwd in ('fwd', 'fwd+bwd')}
    for name, loss in variants.items():  # warm-up
        run(loss, backward=True)
    for _ in range(args.repeats):
        for bwd in ('fwd', 'fwd+bwd'):
            for name, loss in variants.items():
                runs[name, bwd].append(run(loss, bwd == 'fwd+bwd'))
    ratio = statistics.median(
        five / one
        for one, five in zip(runs['one-pass', 'fwd+bwd'], runs['five-pass',
                                                               'fwd+bwd']))
    print(
        json.dumps(
            dict(
                threads=torch.get_num_threads(),
                ratio=ratio,
                **{
                    f'{name} {bwd}': [min(t), statistics.median(t)]
                    for (name, bwd), t in runs.items()
                })))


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
          f'growth over one forward+backward, fresh process per number')
    print(f'{"size":>9} {"loss":>9} {"ssim":>10} {"thr":>3} '
          f'{"fwd ms":>15} {"fwd+bwd ms":>15} {"peak MiB":>9}')
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_='65536')
    passthrough = [
        f'--{k}={getattr(args, k)}'
        for k in ('cameras', 'sources', 'scales', 'repeats', 'threads')
        if getattr(args, k)
    ]

    def call(*worker_args: str) -> dict:
        out = subprocess.run(
            [sys.executable, __file__, '--worker', *worker_args] + passthrough,
            check=True,
            capture_output=True,
            text=True,
            env=env).stdout
        return json.loads(out.strip().splitlines()[-1])

    for size in args.sizes:
        for loss_name in ('plain', 'adaptive'):
            times = call(size, loss_name, 'time')
            for name in SSIMS:
                peak = call(size, loss_name, name)['peak_mib']
                fwd, fwd_bwd = (' / '.join(f'{t:.0f}'
                                           for t in times[f'{name} {k}'])
                                for k in ('fwd', 'fwd+bwd'))
                print(
                    f'{size:>9} {loss_name:>9} {name:>10} '
                    f'{times["threads"]:>3} {fwd:>15} {fwd_bwd:>15} '
                    f'{peak:>9.0f}',
                    flush=True)
            print(f'{"":>9} {loss_name:>9} five-pass / one-pass fwd+bwd time,'
                  f' median over rounds: {times["ratio"]:.2f}')


if __name__ == '__main__':
    main()
