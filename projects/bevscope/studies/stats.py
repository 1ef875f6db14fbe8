"""The numbers of a study: metric keys, seed statistics and verdicts.

Pure functions of the values the runs' JSONs hold; nothing here reads a
file. A metric key of :class:`~projects.bevscope.evaluation.
SurroundDepthMetric` (``depth/[scale_aware/][<group>/]<metric>``) or of
NuScenesMetric is split into (group, protocol, metric) by
:func:`parse_key`; :func:`summarize` gives the mean, the sample standard
deviation and the range over the seeds; :func:`judge` and
:func:`judge_paired` say whether a claim held (docs/studies.md, *Claims*
and *Paired verdicts*).
"""
import statistics
from typing import Dict, List, Optional, Sequence

#: Metric names that improve downwards; the others (a1, a2, a3) upwards.
LOWER_IS_BETTER = ('abs_rel', 'sq_rel', 'rmse', 'rmse_log')
#: Column headers of the metric names the metric reports.
METRIC_NAMES = {
    'abs_rel': 'Abs Rel',
    'sq_rel': 'Sq Rel',
    'rmse': 'RMSE',
    'rmse_log': 'RMSE log',
    'a1': 'a1',
    'a2': 'a2',
    'a3': 'a3',
    'mAP': 'mAP',
    'NDS': 'NDS'
}
#: Detection metrics NuScenesMetric reports (``NuScenes metric/<pred
#: key>_NuScenes/mAP``), tabulated as the group ``detection``.
DET_METRICS = ('mAP', 'NDS')
DET_PREFIX = 'NuScenes metric/'
#: Scaling protocols: key prefix -> table heading.
PROTOCOLS = {'median': 'median scaling', 'scale_aware': 'scale-aware'}
#: Headings of the metric groups SurroundDepthMetric reports.
GROUP_NAMES = {
    '': 'All samples',
    'dynamic': 'Dynamic subset',
    'moving_objects': 'Moving objects',
    'dense': 'All samples, dense GT',
    'dense/dynamic': 'Dynamic subset, dense GT',
    'dense/moving_objects': 'Moving objects, dense GT',
    'detection': 'Detection (NuScenesMetric, all classes)'
}
#: The prefix of SurroundDepthMetric's keys.
PREFIX = 'depth/'


def parse_key(key: str, cam_names: Sequence[str]) -> Optional[tuple]:
    """Split a metric key into (group, protocol, metric).

    ``depth/scale_aware/dynamic/abs_rel`` -> ``('dynamic', 'scale_aware',
    'abs_rel')``; ``depth/abs_rel`` -> ``('', 'median', 'abs_rel')``;
    ``NuScenes metric/pred_instances_3d_NuScenes/mAP`` -> ``('detection',
    'median', 'mAP')`` (per-class APs and errors are not tabulated).

    Args:
        key (str): A key of the test metrics.
        cam_names (Sequence[str]): Camera names; per-camera keys give None.

    Returns:
        tuple, optional: None for a key that is not a depth metric of a
        whole group (another metric, a camera row, an unknown name).
    """
    if key.startswith(DET_PREFIX):  # one prediction key, whole dataset
        name = key.rsplit('/', 1)[-1]
        return (
            'detection', 'median',
            name) if key.count('/') == 2 and (name in DET_METRICS) else None
    if not key.startswith(PREFIX):
        return None
    parts = key[len(PREFIX):].split('/')
    protocol = 'median'
    if parts[0] == 'scale_aware':
        protocol, parts = 'scale_aware', parts[1:]
    if not parts or parts[-1] not in METRIC_NAMES:
        return None
    if any(part in cam_names for part in parts[:-1]):
        return None
    return '/'.join(parts[:-1]), protocol, parts[-1]


def summarize(values: Sequence[float]) -> dict:
    """Mean, sample standard deviation (n - 1; None for n = 1), min, max."""
    return dict(
        n=len(values),
        mean=statistics.mean(values),
        std=statistics.stdev(values) if len(values) > 1 else None,
        min=min(values),
        max=max(values))


def format_cell(stats: Optional[dict]) -> str:
    """``mean ± std [min, max]``, 3 decimals; ``-`` where nothing is."""
    if stats is None:
        return '-'
    std = '-' if stats['std'] is None else f'{stats["std"]:.3f}'
    return (f'{stats["mean"]:.3f} ± {std} '
            f'[{stats["min"]:.3f}, {stats["max"]:.3f}]')


def judge(better: dict, worse: dict, metric: str) -> str:
    """Whether a claim "``better`` beats ``worse``" held over the seeds.

    Held: every seed of ``better`` beats every seed of ``worse`` (the two
    min-max ranges do not overlap, ``better``'s on the good side). Not held:
    the ranges do not overlap, the other way round. Otherwise within the
    spread (seed-to-seed variation is as large as the difference).

    Args:
        better (dict): :func:`summarize` of the run said to be better.
        worse (dict): :func:`summarize` of the run said to be worse.
        metric (str): The metric name (sets the direction).

    Returns:
        str: 'held', 'not held', 'within the spread', or 'not measured
        (fewer than 2 seeds)'.
    """
    if better['n'] < 2 or worse['n'] < 2:
        return 'not measured (fewer than 2 seeds)'
    if metric in LOWER_IS_BETTER:
        held = better['max'] < worse['min']
        reversed_ = worse['max'] < better['min']
    else:
        held = better['min'] > worse['max']
        reversed_ = worse['min'] > better['max']
    if held:
        return 'held'
    if reversed_:
        return 'not held'
    return 'within the spread'


def paired(better: Dict[int, float], worse: Dict[int, float]) -> List[float]:
    """Per seed that both runs finished, in seed order: worse - better."""
    return [worse[s] - better[s] for s in sorted(set(better) & set(worse))]


def judge_paired(diffs: Sequence[float], metric: str) -> str:
    """Whether a claim held on every seed, each seed's runs compared.

    With one seed, every variant starts its shared modules from the same
    weights and sees the training samples in the same order
    (docs/studies.md), so the difference of the two runs of one seed
    cancels that seed's share of the noise.

    Args:
        diffs (Sequence[float]): :func:`paired` (worse - better).
        metric (str): The metric name (sets the claimed sign: positive for
            a metric that improves downwards, negative otherwise).

    Returns:
        str: 'held (paired)' when every difference has the claimed sign,
        'not held (paired)' when every one has the other sign, else
        'mixed (paired)'; 'not measured (fewer than 2 paired seeds)'.
    """
    if len(diffs) < 2:
        return 'not measured (fewer than 2 paired seeds)'
    sign = 1 if metric in LOWER_IS_BETTER else -1
    if all(d * sign > 0 for d in diffs):
        return 'held (paired)'
    if all(d * sign < 0 for d in diffs):
        return 'not held (paired)'
    return 'mixed (paired)'


def format_diffs(diffs: Sequence[float]) -> str:
    """``mean [min, max]`` of paired differences, signed, 3 decimals."""
    if not diffs:
        return '-'
    return (f'{statistics.mean(diffs):+.3f} '
            f'[{min(diffs):+.3f}, {max(diffs):+.3f}]')
