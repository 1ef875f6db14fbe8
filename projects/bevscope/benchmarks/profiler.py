"""The torch profiler's table of the operators with the most self time."""
from typing import Callable

import torch
from torch.profiler import ProfilerActivity, profile


def top_operators(fn: Callable[[], object], device: str, rows: int) -> str:
    """Profiler table of one call of ``fn`` (after the timed runs).

    Args:
        fn (callable): The step, called without arguments.
        device (str): ``cpu`` or ``cuda``.
        rows (int): How many operators the table lists.

    Returns:
        str: The ``rows`` operators with the most self time (CUDA time on
        CUDA), as the profiler formats them.
    """
    activities = [ProfilerActivity.CPU]
    if device == 'cuda':
        activities.append(ProfilerActivity.CUDA)
    with profile(activities=activities) as prof:
        fn()
        if device == 'cuda':
            torch.cuda.synchronize()
    key = f'self_{"cuda" if device == "cuda" else "cpu"}_time_total'
    return prof.key_averages().table(sort_by=key, row_limit=rows)
