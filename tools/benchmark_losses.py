"""Time and peak memory of the full photometric loss on CPU.

    python tools/benchmark_losses.py --sizes 96x160 352x640

One setting = one input size x one loss (plain / adaptive) x one SSIM:
``kernel`` (the losses' default on the CPU: the photometric error of
``projects/bevscope/ops/photometric_cpu.cpp``, SSIM, L1 and channel mean
fused, forward and backward; left out where it cannot be built),
``bevscope`` (the PyTorch :class:`SSIM`, ``cpu_kernel=False``: separable
centred window statistics, each input's own computed on its own shape so a
target's once for all its sources, hand-written backward), ``one-pass`` (the
textbook
``E[x^2] - E[x]^2`` form, the five local means from one ``avg_pool2d`` over
the channel-stacked ``[x, y, x^2, y^2, xy]``, autograd; what shipped
before) and ``five-pass`` (the same with one pooling per mean), everything
else shared. Inputs: one sample of N cameras (batch B*N), S temporal
sources warped at 4 scales (each at input resolution, requiring grad),
validity masks, the S unwarped sources for automasking (and, for the
adaptive loss, its ``S``).

Reported per setting:
* ``fwd`` / ``fwd+bwd``: wall time (ms), best and median of ``--repeats``
  runs after one warm-up run, the SSIM variants taking turns in one
  process (on a shared machine the best is the intrinsic cost, the median
  what one gets), and each variant's median per-round ratio over
  ``bevscope``;
* ``peak``: growth of the process's peak resident set (``ru_maxrss``) over
  one forward+backward, in a fresh process per variant, i.e. the memory
  the loss needs on top of its inputs (autograd's saved tensors,
  temporaries, the input gradients) at its worst moment. Workers run with
  glibc's mmap threshold fixed at 64 KiB (``MALLOC_MMAP_THRESHOLD_``) so
  that freed tensors go back to the OS and the resident set follows the
  live tensors; with glibc's adaptive threshold the figure depends on the
  allocation history.
* ``err``: largest |SSIM - float64 reference| of each variant in float32
  on random and on bright, nearly flat images (where ``E[x^2] - E[x]^2``
  cancels); for ``kernel`` of the channel mean of SSIM, the only SSIM it
  returns.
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
from typing import Dict, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from projects.bevscope.models import losses  # noqa: E402
from projects.bevscope.ops import cpu_ops  # noqa: E402


class OnePassSSIM(losses.SSIM):
    """Raw-moment SSIM, the five means from one pooling (autograd)."""

    def local_means(self, x: Tensor, y: Tensor) -> Tuple[Tensor, ...]:
        """mu_x, mu_y, E[x^2], E[y^2], E[xy], each (M, C, H, W)."""
        x = F.pad(x, (1, 1, 1, 1), mode='reflect')
        y = F.pad(y, (1, 1, 1, 1), mode='reflect')
        stacked = torch.cat([x, y, x * x, y * y, x * y], dim=1)
        mu_x, mu_y, e_xx, e_yy, e_xy = F.avg_pool2d(
            stacked, 3, stride=1).chunk(
                5, dim=1)
        return mu_x.clone(), mu_y.clone(), e_xx, e_yy, e_xy

    def forward(self,
                x: Tensor,
                y: Tensor,
                y_stats: Optional[Dict[str, Tensor]] = None) -> Tensor:
        """SSIM map of the broadcast shape of x and y (``y_stats``, the
        shipped SSIM's precomputed target statistics, are not used)."""
        x, y = torch.broadcast_tensors(x, y)
        c, h, w = x.shape[-3:]
        mu_x, mu_y, e_xx, e_yy, e_xy = self.local_means(
            x.reshape(-1, c, h, w), y.reshape(-1, c, h, w))
        mu_xy = mu_x * mu_y
        mu_sq = mu_x * mu_x + mu_y * mu_y
        num = (2 * mu_xy + self.c1) * (2 * (e_xy - mu_xy) + self.c2)
        den = (mu_sq + self.c1) * (e_xx + e_yy - mu_sq + self.c2)
        return (num / den).reshape(x.shape)


class FivePassSSIM(OnePassSSIM):
    """The same raw-moment SSIM with a separate pooling per local mean."""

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
        default=['96x160', '352x640'],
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
    return dict(target=target, warped=warped, valid=valid, identity=raw)


#: The SSIM of each variant; ``kernel``'s is inside the compiled kernel
#: (left out where it cannot be built).
SSIMS = dict(({
    'kernel': None
} if cpu_ops() is not None else {}), **{
    'bevscope': losses.SSIM,
    'one-pass': OnePassSSIM,
    'five-pass': FivePassSSIM
})


def build(loss_name: str, ssim_name: str) -> losses.PhotometricLoss:
    """The loss to measure, with the SSIM variant swapped in."""
    cls = (
        losses.AdaptivePhotometricLoss
        if loss_name == 'adaptive' else losses.PhotometricLoss)
    loss = cls(cpu_kernel=ssim_name == 'kernel')
    if SSIMS[ssim_name] is not None:
        loss.ssim = SSIMS[ssim_name]()
    return loss


def worker(args: argparse.Namespace) -> None:
    """Measure one setting and print it as one JSON line.

    ``what`` is an SSIM variant (peak memory of one forward+backward of that
    variant, alone in this process) or ``time`` (all variants timed
    alternately in this process, so that a shared machine's load hits
    them alike).
    """
    size, loss_name, what = args.worker
    h, w = (int(x) for x in size.lower().split('x'))
    if args.threads:
        torch.set_num_threads(args.threads)
    inputs = make_inputs(args, h, w)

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
    ours = runs['bevscope', 'fwd+bwd']
    ratios = {
        name: statistics.median(t / o
                                for t, o in zip(runs[name, 'fwd+bwd'], ours))
        for name in variants
    }
    print(
        json.dumps(
            dict(
                threads=torch.get_num_threads(),
                ratios=ratios,
                **{
                    f'{name} {bwd}': [min(t), statistics.median(t)]
                    for (name, bwd), t in runs.items()
                })))


def ssim_errors() -> Dict[str, float]:
    """Largest |SSIM - float64 reference| of each variant in float32.

    On random sources near random targets and on bright, nearly flat ones
    (variances ~1e-4 at means ~0.9, where raw moments cancel).
    """
    g = torch.Generator().manual_seed(0)
    target = torch.rand(2, 1, 3, 31, 37, generator=g)
    flat = 0.9 + 0.02 * torch.rand(target.shape, generator=g)
    pairs = [(target + 0.3 * torch.rand(2, 3, 3, 31, 37, generator=g) - 0.15,
              target),
             (flat + 0.01 * torch.rand(2, 3, 3, 31, 37, generator=g), flat)]
    errors = dict.fromkeys(SSIMS, 0.0)
    for x, y in pairs:
        truth = FivePassSSIM()(x.double(), y.double())
        for name, cls in SSIMS.items():
            if cls is None:  # the kernel: SSIM's channel mean
                ssim = build('plain', name).error(x, y[:, 0])['ssim']
                err = ssim.double() - truth.mean(2, keepdim=True)
            else:
                err = cls()(x, y).double() - truth
            errors[name] = max(errors[name], err.abs().max().item())
    return errors


def main() -> None:
    """Run every setting in its own process and print a table."""
    args = parse_args()
    if args.worker:
        worker(args)
        return
    errors = ssim_errors()
    print(f'{args.cameras} cameras, {args.sources} sources, {args.scales} '
          f'scales; ms: best / median of {args.repeats}; peak = ru_maxrss '
          f'growth over one forward+backward, fresh process per number; '
          f'err = max |SSIM - float64 reference| in float32')
    print(f'{"size":>9} {"loss":>9} {"ssim":>10} {"thr":>3} '
          f'{"fwd ms":>15} {"fwd+bwd ms":>15} {"peak MiB":>9} '
          f'{"x time":>6} {"err":>8}')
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
                    f'{peak:>9.0f} {times["ratios"][name]:>6.2f} '
                    f'{errors[name]:>8.1e}',
                    flush=True)
    print('x time: fwd+bwd time over bevscope\'s, median of the per-round '
          'ratios')


if __name__ == '__main__':
    main()
