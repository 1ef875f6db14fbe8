"""Clocks, timed repetitions and interleaved rounds of the benchmarks."""
import resource
import statistics
import time
from typing import Callable, Iterator, Tuple

import torch

#: ``--clock`` choices: the wall time, or the process's CPU time (all its
#: threads; on a CPU shared with other jobs, the compute, not the waiting).
CLOCKS = {'wall': time.perf_counter, 'cpu': time.process_time}


def max_rss_mib() -> float:
    """Peak resident set of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def round_orders(rounds: int) -> Iterator[Tuple[int, int]]:
    """The order of two steps in each of ``rounds`` interleaved rounds:
    ``(0, 1)``, ``(1, 0)``, ``(0, 1)``, ..., so that a drift of the machine
    hits both steps alike."""
    for i in range(rounds):
        yield (0, 1) if i % 2 == 0 else (1, 0)


def time_call(fn: Callable[[], object],
              device: str,
              clock: str = 'wall') -> float:
    """Seconds of one call of ``fn`` on ``clock`` (synchronised on CUDA)."""
    now = CLOCKS[clock]
    if device == 'cuda':
        torch.cuda.synchronize()
    start = now()
    fn()
    if device == 'cuda':
        torch.cuda.synchronize()
    return now() - start


def timed(fn: Callable[[], object],
          iters: int,
          device: str,
          clock: str = 'wall') -> float:
    """Median time of ``fn`` over ``iters`` runs after one warm-up.

    Args:
        fn (callable): The step, called without arguments.
        iters (int): Timed runs.
        device (str): ``cpu`` or ``cuda`` (then synchronised around a run).
        clock (str): A key of :data:`CLOCKS`. Defaults to ``'wall'``.

    Returns:
        float: Seconds.
    """
    fn()
    return statistics.median(
        time_call(fn, device, clock) for _ in range(iters))


def timed_pair(fn_a: Callable[[], object],
               fn_b: Callable[[], object],
               iters: int,
               device: str,
               clock: str = 'wall') -> Tuple[float, float]:
    """Median times of ``fn_a`` and ``fn_b`` in ``iters`` interleaved
    rounds after one warm-up of each; the order within a round alternates
    (:func:`round_orders`).

    Returns:
        tuple[float, float]: Seconds of ``fn_a`` and of ``fn_b``.
    """
    fns = (fn_a, fn_b)
    fn_a()
    fn_b()
    times = ([], [])
    for order in round_orders(iters):
        for which in order:
            times[which].append(time_call(fns[which], device, clock))
    return statistics.median(times[0]), statistics.median(times[1])
