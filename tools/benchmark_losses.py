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
import os.path as osp
import sys

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from projects.bevscope import benchmarks  # noqa: E402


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


def main() -> None:
    """Run every setting in its own process and print a table."""
    args = parse_args()
    if args.worker:
        print(
            json.dumps(
                benchmarks.measure_losses(
                    *args.worker,
                    cameras=args.cameras,
                    sources=args.sources,
                    scales=args.scales,
                    repeats=args.repeats,
                    threads=args.threads)))
        return
    errors = benchmarks.ssim_errors()
    print(
        benchmarks.loss_header(args.cameras, args.sources, args.scales,
                               args.repeats))
    options = benchmarks.loss_worker_options(
        cameras=args.cameras,
        sources=args.sources,
        scales=args.scales,
        repeats=args.repeats,
        threads=args.threads)
    for size in args.sizes:
        for loss_name in benchmarks.LOSSES:
            times = benchmarks.run_loss_worker(__file__,
                                               [size, loss_name, 'time'],
                                               options)
            for name in benchmarks.ssim_variants():
                peak = benchmarks.run_loss_worker(__file__,
                                                  [size, loss_name, name],
                                                  options)['peak_mib']
                print(
                    benchmarks.loss_row(size, loss_name, name, times, peak,
                                        errors[name]),
                    flush=True)
    print(benchmarks.LOSS_FOOTNOTE)


if __name__ == '__main__':
    main()
