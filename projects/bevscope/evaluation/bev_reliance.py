"""BEV reliance: how much a checkpoint's depth reads the BEV's content.

docs/design.md "The BEV must be read, not just present": a depth head can learn
to need *some* BEV without reading it. A checkpoint is evaluated three ways on
the test split, the same samples and frames each time:

- ``own``: every sample with its own BEV (the config as it is);
- ``swapped``: ScopeHead gets the BEV of another sample of the split, its
  partner (``BEVScope(swap_bev=True)``, ``SurroundDepthDataset(
  bev_swap_seed=...)``): a real BEV of the wrong scene;
- ``zeroed``: ScopeHead gets a zero BEV (``BEVScope(zero_bev=True)``).

``bev_reliance = (AbsRel_swapped - AbsRel) / AbsRel``: 0 for a head that
ignores the BEV's content, 0.1 where another scene's BEV costs 10 % Abs Rel.
The zeroed figure, ``(AbsRel_zeroed - AbsRel) / AbsRel``, only says whether
the head needs a BEV to be there. Both for the median-scaled and the
scale-aware protocol.
"""
import copy
import os.path as osp
import time
from typing import Dict, Optional

from mmengine.config import Config

#: The three evaluations: name -> (swap_bev, zero_bev).
CONTROLS = {
    'own': (False, False),
    'swapped': (True, False),
    'zeroed': (False, True),
}
#: Protocol -> the metric's Abs Rel key (after its ``depth/`` prefix).
PROTOCOLS = {'median': 'abs_rel', 'scale_aware': 'scale_aware/abs_rel'}


def bev_reliance(abs_rel: float, abs_rel_control: float) -> float:
    """Relative Abs Rel change of a control against the own BEV.

    Args:
        abs_rel (float): Abs Rel with every sample's own BEV.
        abs_rel_control (float): Abs Rel of the control (swapped or zeroed
            BEV).

    Returns:
        float: ``(abs_rel_control - abs_rel) / abs_rel``.
    """
    if not abs_rel > 0:
        raise ValueError(f'bev_reliance: Abs Rel must be > 0, got {abs_rel}')
    return (abs_rel_control - abs_rel) / abs_rel


def control_configs(cfg: Config, seed: int = 0) -> Dict[str, Config]:
    """The test config of each evaluation of :data:`CONTROLS`.

    Args:
        cfg (Config): A BEVScope config with a BEV encoder; its own
            ``zero_bev`` / ``swap_bev`` / ``bev_swap_seed`` are replaced.
        seed (int): ``bev_swap_seed`` of the swapped evaluation (which
            sample is whose partner). Defaults to 0.

    Returns:
        dict[str, Config]: ``own``, ``swapped``, ``zeroed``; each with its
        own ``work_dir`` below the given one (``WORK_DIR/own``, ...).
    """
    if cfg.model.get('bev_encoder') is None:
        raise ValueError('bev_reliance: the config has no bev_encoder, so '
                         'no BEV to swap or zero')
    dataset = cfg.test_dataloader.dataset
    if dataset.get('type') != 'SurroundDepthDataset':
        raise ValueError(f'bev_reliance: test_dataloader.dataset must be a '
                         f'SurroundDepthDataset, got {dataset.get("type")}')
    out, stamp = {}, time.strftime('%Y%m%d_%H%M%S')
    for name, (swap, zero) in CONTROLS.items():
        run = copy.deepcopy(cfg)
        run.model.swap_bev, run.model.zero_bev = swap, zero
        run.test_dataloader.dataset.bev_swap_seed = seed if swap else None
        run.work_dir = osp.join(cfg.work_dir, name)
        # mmengine's logger and visualizer are named by the experiment
        run.experiment_name = f'bev_reliance_{name}_{stamp}'
        out[name] = run
    return out


def reliance_summary(metrics: Dict[str, Dict[str, float]],
                     prefix: str = 'depth') -> dict:
    """Abs Rel of the three evaluations and the two reliance figures.

    Args:
        metrics (dict[str, dict[str, float]]): Per evaluation (``own``,
            ``swapped``, ``zeroed``) the metrics of
            :class:`SurroundDepthMetric`.
        prefix (str): The metric's prefix. Defaults to 'depth'.

    Returns:
        dict: ``abs_rel``: evaluation -> protocol -> Abs Rel, and
        ``reliance``: ``swapped`` / ``zeroed`` -> protocol -> figure.
    """
    abs_rel = {
        name: {
            protocol: float(metrics[name][f'{prefix}/{key}'])
            for protocol, key in PROTOCOLS.items()
        }
        for name in CONTROLS
    }
    reliance = {
        name: {
            protocol: bev_reliance(abs_rel['own'][protocol], value)
            for protocol, value in abs_rel[name].items()
        }
        for name in ('swapped', 'zeroed')
    }
    return dict(abs_rel=abs_rel, reliance=reliance)


def format_reliance(summary: dict) -> str:
    """A Markdown table of :func:`reliance_summary`."""
    lines = [
        '| BEV given to the depth head | Abs Rel | scale-aware |',
        '|---|---|---|',
    ]
    for name, row in summary['abs_rel'].items():
        lines.append(f'| {name} | {row["median"]:.4f} | '
                     f'{row["scale_aware"]:.4f} |')
    labels = dict(
        swapped='bev_reliance (swapped vs own)',
        zeroed='zeroed vs own (presence only)')
    for name, row in summary['reliance'].items():
        lines.append(f'| {labels[name]} | {row["median"]:+.2%} | '
                     f'{row["scale_aware"]:+.2%} |')
    return '\n'.join(lines)


def evaluate_bev_reliance(cfg: Config,
                          checkpoint: str,
                          seed: int = 0,
                          prefix: Optional[str] = None) -> dict:
    """Evaluate a checkpoint with its own, a swapped and a zeroed BEV.

    Each evaluation is ``tools/test.py``'s: mmengine's Runner on
    ``test_dataloader`` and ``test_evaluator`` (a Runner each, with the
    configs of :func:`control_configs`).

    Args:
        cfg (Config): The run's config (with ``work_dir``).
        checkpoint (str): The checkpoint to evaluate.
        seed (int): ``bev_swap_seed`` of the swapped evaluation.
            Defaults to 0.
        prefix (str, optional): The metric's prefix. Defaults to None
            (``depth``).

    Returns:
        dict: :func:`reliance_summary` plus ``metrics``, every metric of
        each evaluation.
    """
    from mmengine.runner import Runner
    metrics = {}
    for name, run in control_configs(cfg, seed).items():
        run.load_from = checkpoint
        metrics[name] = dict(Runner.from_cfg(run).test())
    summary = reliance_summary(metrics, prefix or 'depth')
    summary['metrics'] = metrics
    return summary
