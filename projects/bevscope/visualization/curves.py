"""Learning curves from mmengine's logs: read, tabulate, draw.

mmengine's ``LocalVisBackend`` writes every logged scalar to
``<work_dir>/<timestamp>/vis_data/scalars.json``, one JSON object a line:
training lines carry ``iter``, validation lines carry ``step`` (the epoch,
for an epoch-based loop) and, with :class:`SplitsValLoop`, ``train_iter``.
A resumed run writes a new timestamp folder; the folders are read in
order and a later validation at the same training iteration replaces an
earlier one (several validations within one epoch, as
:class:`StepValTrainLoop` makes them, share their ``step``, not their
``train_iter``).
"""
import json
import os.path as osp
from glob import glob
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..utils.fileio import atomic_path

Curve = Tuple[np.ndarray, np.ndarray]  # (training iterations, values)
#: Prefix of BEVDiagnosticsHook's training-time readings.
DIAGNOSTICS = 'bev/'


def read_val_records(work_dir: str,
                     iters_per_epoch: Optional[int] = None) -> List[dict]:
    """Every validation's metrics of one run, in training order.

    Args:
        work_dir (str): The run's work dir (holding ``<timestamp>/vis_data``).
        iters_per_epoch (int, optional): Places a validation that did not
            log ``train_iter`` (a plain ``ValLoop``) at its epoch times
            this. Defaults to None (such a validation is an error).

    Returns:
        list[dict]: One dict per validation with ``train_iter`` (the
        training iterations done) and every metric.

    Raises:
        FileNotFoundError: No ``scalars.json`` under ``work_dir``.
        ValueError: A line is not JSON, or a validation cannot be placed.
    """
    paths = sorted(glob(osp.join(work_dir, '*', 'vis_data', 'scalars.json')))
    if not paths:
        raise FileNotFoundError(f'{work_dir}: no */vis_data/scalars.json '
                                f'(was it trained with LocalVisBackend?)')
    rows = []
    for path in paths:
        with open(path) as f:
            for number, line in enumerate(f, 1):
                try:
                    row = json.loads(line)
                except json.JSONDecodeError as err:
                    raise ValueError(f'{path}:{number}: not JSON ({err})')
                # a validation: no 'iter'; BEVDiagnosticsHook rows of runs
                # before it logged 'iter' hold only its bev/ readings
                if 'iter' not in row and 'step' in row and any(
                        not k.startswith(DIAGNOSTICS)
                        for k in row if k != 'step'):
                    rows.append(row)
    by_iter: Dict[int, dict] = {}
    for row in rows:
        if 'train_iter' in row:
            at = int(row['train_iter'])
        elif iters_per_epoch is None:
            raise ValueError(f'{work_dir}: the validation at step '
                             f'{row["step"]} logged no train_iter (not '
                             f'SplitsValLoop); give iters_per_epoch')
        else:
            at = int(row['step']) * iters_per_epoch
        by_iter[at] = dict(row, train_iter=at)
    return [by_iter[at] for at in sorted(by_iter)]


def curve(records: Sequence[dict], key: str) -> Curve:
    """One metric against training iterations.

    Args:
        records (Sequence[dict]): :func:`read_val_records`.
        key (str): A metric, e.g. ``'depth/abs_rel'``.

    Returns:
        tuple[np.ndarray, np.ndarray]: Iterations and values of the
        validations that logged ``key``.

    Raises:
        KeyError: No validation logged ``key``; the message lists some
            keys that were.
    """
    rows = [r for r in records if key in r]
    if not rows:
        known = sorted({k for r in records for k in r})[:12]
        raise KeyError(f'no validation logged {key!r}; e.g. {known}')
    return (np.array([r['train_iter'] for r in rows],
                     dtype=float), np.array([r[key] for r in rows],
                                            dtype=float))


def band(curves: Sequence[Curve]) -> Tuple[np.ndarray, ...]:
    """Mean, min and max over seeds at the iterations all of them have.

    Args:
        curves (Sequence[Curve]): One curve per seed.

    Returns:
        tuple[np.ndarray, ...]: ``iters, mean, low, high``.
    """
    common = sorted(set.intersection(*(set(c[0].tolist()) for c in curves)))
    iters = np.array(common, dtype=float)
    values = np.stack([
        np.array([dict(zip(it.tolist(), val.tolist()))[i] for i in common])
        for it, val in curves
    ])
    return iters, values.mean(0), values.min(0), values.max(0)


def curve_table(runs: Dict[str, Sequence[Curve]]) -> str:
    """Markdown: a row per training iteration, a column per run.

    Args:
        runs (dict[str, Sequence[Curve]]): Label -> one curve per seed.

    Returns:
        str: Each cell ``mean [min, max]`` over the seeds (the value alone
        for one seed), 3 decimals; ``-`` where a run has no validation at
        that iteration common to its seeds.
    """
    cells = {}
    for label, curves in runs.items():
        for i, m, lo, hi in zip(*band(curves)):
            cells[int(i), label] = (f'{m:.3f} [{lo:.3f}, {hi:.3f}]'
                                    if len(curves) > 1 else f'{m:.3f}')
    lines = [
        '| iteration | ' + ' | '.join(runs) + ' |',
        '|---|' + '---|' * len(runs)
    ]
    for i in sorted({i for i, _ in cells}):
        lines.append(f'| {i} | ' +
                     ' | '.join(cells.get((i, r), '-') for r in runs) + ' |')
    return '\n'.join(lines)


def _draw(ax, runs: Dict[str, Sequence[Curve]], ylabel: str,
          title: Optional[str]) -> None:
    """Each run's mean line and min-max band on one axes."""
    for label, curves in runs.items():
        iters, mean, low, high = band(curves)
        seeds = f' ({len(curves)} seeds)' if len(curves) > 1 else ''
        line, = ax.plot(iters, mean, marker='.', label=label + seeds)
        if len(curves) > 1:
            ax.fill_between(
                iters, low, high, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel('training iterations')
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot_curves(runs: Dict[str, Sequence[Curve]],
                path: str,
                ylabel: str,
                title: Optional[str] = None) -> str:
    """Draw each run's mean curve with its min-max band over seeds.

    Args:
        runs (dict[str, Sequence[Curve]]): Label -> one curve per seed.
        path (str): The PNG to write (written to a temporary file and
            renamed, so a reader never sees half a picture).
        ylabel (str): The metric's name on the y axis.
        title (str, optional): Figure title. Defaults to None.

    Returns:
        str: ``path``.
    """
    return plot_panels({title or '': runs}, path, ylabel, columns=1)


def plot_panels(panels: Dict[str, Dict[str, Sequence[Curve]]],
                path: str,
                ylabel: str,
                columns: int = 2) -> str:
    """One figure of several :func:`plot_curves` panels (e.g. one per
    metric group and protocol).

    Args:
        panels (dict[str, dict[str, Sequence[Curve]]]): Panel title ->
            label -> one curve per seed; panels fill the rows in order.
        path (str): The PNG to write (atomically, as :func:`plot_curves`).
        ylabel (str): The metric's name on every y axis.
        columns (int): Panels per row. Defaults to 2.

    Returns:
        str: ``path``.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    columns = max(1, min(columns, len(panels)))
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(
        rows,
        columns,
        figsize=(6.4 * columns, 4.0 * rows),
        dpi=120,
        squeeze=False)
    for ax, (title, runs) in zip(axes.flat, panels.items()):
        _draw(ax, runs, ylabel, title)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp)
    finally:
        plt.close(fig)
    return path
