"""The loss benchmark: time and peak memory of the full photometric loss.

One setting is one input size x one loss (``plain`` / ``adaptive``) x one
SSIM variant (:mod:`.ssim_variants`); :func:`measure_losses` is one worker
process's measurement, :func:`run_loss_worker` starts one
(docs/benchmarks.md; ``tools/benchmark_losses.py``).
"""
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Dict, List, Optional

import torch

from ..models import losses
from .ssim_variants import build_loss, ssim_variants
from .timing import max_rss_mib

#: The losses of a setting.
LOSSES = ('plain', 'adaptive')
#: glibc's mmap threshold of a worker (64 KiB): freed tensors go back to
#: the OS, so that the resident set follows the live tensors.
MMAP_THRESHOLD = '65536'
#: The table's last line.
LOSS_FOOTNOTE = ("x time: fwd+bwd time over bevscope's, median of the "
                 'per-round ratios')


def make_inputs(cameras: int, sources: int, scales: int, h: int,
                w: int) -> Dict[str, object]:
    """Loss inputs for one sample: batch = cameras, in [0, 1].

    Returns:
        dict: ``target`` (B, 3, h, w); per scale, ``warped`` (B, S, 3, h,
        w), requiring grad, and ``valid`` (B, S, 1, h, w) masks;
        ``identity``, the S unwarped sources (B, S, 3, h, w).
    """
    g = torch.Generator().manual_seed(0)
    b, s = cameras, sources
    target = torch.rand(b, 3, h, w, generator=g)
    raw = torch.rand(b, s, 3, h, w, generator=g)
    warped = [
        torch.rand(b, s, 3, h, w, generator=g).requires_grad_()
        for _ in range(scales)
    ]
    valid = [torch.rand(b, s, 1, h, w, generator=g) > 0.1 for _ in warped]
    return dict(target=target, warped=warped, valid=valid, identity=raw)


def run_loss(loss: losses.PhotometricLoss, inputs: dict,
             backward: bool) -> float:
    """Milliseconds (wall) of one forward (and backward) of the loss; the
    inputs' gradients are cleared after."""
    start = time.perf_counter()
    value = loss(**inputs)
    if backward:
        value.backward()
        for x in inputs['warped']:
            x.grad = None
    return 1e3 * (time.perf_counter() - start)


def time_variants(loss_name: str, inputs: dict,
                  repeats: int) -> Dict[str, object]:
    """Every SSIM variant of a loss timed in turns, after one warm-up each:
    per repeat, all forwards, then all forwards+backwards.

    Returns:
        dict: ``threads``; ``'<variant> fwd'`` and ``'<variant> fwd+bwd'``:
        ``[best, median]`` ms; ``ratios``: per variant the median per-round
        ratio of its fwd+bwd time over ``bevscope``'s.
    """
    variants = {name: build_loss(loss_name, name) for name in ssim_variants()}
    runs = {(name, bwd): [] for name in variants for bwd in ('fwd', 'fwd+bwd')}
    for name, loss in variants.items():  # warm-up
        run_loss(loss, inputs, backward=True)
    for _ in range(repeats):
        for bwd in ('fwd', 'fwd+bwd'):
            for name, loss in variants.items():
                runs[name,
                     bwd].append(run_loss(loss, inputs, bwd == 'fwd+bwd'))
    ours = runs['bevscope', 'fwd+bwd']
    ratios = {
        name: statistics.median(t / o
                                for t, o in zip(runs[name, 'fwd+bwd'], ours))
        for name in variants
    }
    return dict(
        threads=torch.get_num_threads(),
        ratios=ratios,
        **{
            f'{name} {bwd}': [min(t), statistics.median(t)]
            for (name, bwd), t in runs.items()
        })


def measure_losses(size: str,
                   loss_name: str,
                   what: str,
                   cameras: int = 6,
                   sources: int = 2,
                   scales: int = 4,
                   repeats: int = 5,
                   threads: Optional[int] = None) -> Dict[str, object]:
    """Measure one setting in this process.

    Args:
        size (str): ``HxW``.
        loss_name (str): One of :data:`LOSSES`.
        what (str): An SSIM variant: the peak memory of one
            forward+backward of that variant, alone in this process
            (``peak_mib``); or ``time``: :func:`time_variants`, all
            variants timed in turns, so that a shared machine's load hits
            them alike.
        cameras (int): Batch. Defaults to 6.
        sources (int): Temporal sources, S. Defaults to 2.
        scales (int): Warped scales. Defaults to 4.
        repeats (int): Timed rounds. Defaults to 5.
        threads (int, optional): torch threads. Defaults to torch's.
    """
    h, w = (int(x) for x in size.lower().split('x'))
    if threads:
        torch.set_num_threads(threads)
    inputs = make_inputs(cameras, sources, scales, h, w)
    if what in ssim_variants():
        loss = build_loss(loss_name, what)
        before = max_rss_mib()
        run_loss(loss, inputs, backward=True)
        return dict(peak_mib=max_rss_mib() - before)
    return time_variants(loss_name, inputs, repeats)


def loss_worker_options(**options: Optional[int]) -> List[str]:
    """``--name=value`` of each option that is set (not 0 or None), in
    the given order: what a worker is passed of the command line."""
    return [f'--{k}={v}' for k, v in options.items() if v]


def run_loss_worker(script: str, worker_args: List[str],
                    options: List[str]) -> dict:
    """Run ``script --worker ARGS OPTIONS`` with glibc's mmap threshold
    fixed (:data:`MMAP_THRESHOLD`) and read its last line, one JSON dict.

    Raises:
        subprocess.CalledProcessError: Where the worker fails.
    """
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_=MMAP_THRESHOLD)
    out = subprocess.run(
        [sys.executable, script, '--worker', *worker_args] + options,
        check=True,
        capture_output=True,
        text=True,
        env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def loss_header(cameras: int, sources: int, scales: int, repeats: int) -> str:
    """The table's two head lines: the setting, then the column titles."""
    return (f'{cameras} cameras, {sources} sources, {scales} '
            f'scales; ms: best / median of {repeats}; peak = ru_maxrss '
            f'growth over one forward+backward, fresh process per number; '
            f'err = max |SSIM - float64 reference| in float32\n'
            f'{"size":>9} {"loss":>9} {"ssim":>10} {"thr":>3} '
            f'{"fwd ms":>15} {"fwd+bwd ms":>15} {"peak MiB":>9} '
            f'{"x time":>6} {"err":>8}')


def loss_row(size: str, loss_name: str, name: str, times: dict, peak: float,
             error: float) -> str:
    """One variant's line of the table.

    Args:
        size (str): ``HxW``.
        loss_name (str): The loss.
        name (str): The SSIM variant.
        times (dict): :func:`time_variants` of the loss.
        peak (float): The variant's peak memory, MiB.
        error (float): The variant's SSIM error.
    """
    fwd, fwd_bwd = (' / '.join(f'{t:.0f}' for t in times[f'{name} {k}'])
                    for k in ('fwd', 'fwd+bwd'))
    return (f'{size:>9} {loss_name:>9} {name:>10} '
            f'{times["threads"]:>3} {fwd:>15} {fwd_bwd:>15} '
            f'{peak:>9.0f} {times["ratios"][name]:>6.2f} '
            f'{error:>8.1e}')
