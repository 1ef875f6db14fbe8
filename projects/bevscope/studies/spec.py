"""A study file and its runs: loading, checking, the runs' settings.

A study is a small Python file (``configs/studies/``, read with
mmengine's ``Config``, so ``_base_`` works) naming configs, seeds and a
shared budget; :func:`load_study` checks it and expands it into one *spec*
per run and seed. A run's *settings* (:func:`run_settings`: config,
overrides, initialisation, validation interval) say which training it is;
a stored result or work dir made with other settings is refused
(:func:`check_settings`).
"""
import json
import os
import os.path as osp
import re
from typing import Any, Dict, List, Optional, Sequence

from mmengine.config import Config

from ..utils.fileio import atomic_open
from .stats import METRIC_NAMES, PROTOCOLS

#: How the runs' initial weights are drawn: every module from a generator
#: seeded by (seed, its name), so that one seed starts every variant's shared
#: modules alike (``PairedInitHook``).
INIT = 'by_name'
#: The keys of a run's settings (:func:`run_settings`).
SETTINGS = ('config', 'cfg_options', 'init', 'eval_every')


class StudyError(ValueError):
    """A study file or result that cannot be used, said in one line."""


def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (tuples become lists)."""
    return json.loads(json.dumps(value))


def slug(name: str) -> str:
    """A file-name-safe form of a run name (``'bev again'`` ->
    ``'bev_again'``), as its work dir and result file are named."""
    return re.sub(r'[^A-Za-z0-9.+-]+', '_', name).strip('_')


def select_specs(study: dict,
                 seeds: Optional[Sequence[int]] = None,
                 runs: Optional[Sequence[str]] = None) -> List[dict]:
    """The specs of some seeds and runs of a study, in the study's order.

    ``tools/study.py --seeds 2 --runs camera-only`` trains only those; the
    table still shows every finished run of the study.

    Args:
        study (dict): The output of :func:`load_study`.
        seeds (Sequence[int], optional): Seeds of the study to keep.
            Defaults to None (every seed).
        runs (Sequence[str], optional): Run names of the study to keep.
            Defaults to None (every run).

    Returns:
        list[dict]: The kept entries of ``study['specs']``.

    Raises:
        StudyError: A seed or run name the study does not have (or an
            empty selection).
    """
    names = [run['name'] for run in study['runs']]
    for kind, chosen, known in (('seed', seeds, study['seeds']), ('run', runs,
                                                                  names)):
        if chosen is None:
            continue
        if not chosen:
            raise StudyError(f'{study["path"]}: no {kind} chosen')
        unknown = [c for c in chosen if c not in known]
        if unknown:
            raise StudyError(f'{study["path"]}: no {kind} {unknown[0]!r} in '
                             f'the study ({kind}s: {known})')
    return [
        spec for spec in study['specs']
        if (seeds is None or spec['seed'] in seeds) and (
            runs is None or spec['run'] in runs)
    ]


def load_study(path: str,
               work_dir: Optional[str] = None,
               cfg_options: Optional[Dict[str, Any]] = None) -> dict:
    """Read and check a study file; expand it into one spec per run.

    Args:
        path (str): The study file.
        work_dir (str, optional): Where the runs and the table go. Defaults
            to ``work_dirs/studies/<study file name>``.
        cfg_options (dict, optional): Overrides added to every run after
            the study's own. Defaults to None.

    Returns:
        dict: ``name``, ``path``, ``title``, ``work_dir``, ``runs`` (the
        study's run entries), ``seeds``, ``cfg_options`` (shared, the
        study's and ``cfg_options``), ``extra_options`` (``cfg_options``),
        ``work_dir_option`` (``work_dir``),
        ``subsets``, ``metrics``, ``claims``, ``eval_every`` and ``specs``,
        one dict per run and seed, seed-major (every run's first seed, then
        every run's second, ...): ``run``, ``seed``, ``config``,
        ``cfg_options`` (all overrides, seed included), ``init``,
        ``eval_every`` (where the study sets it), ``work_dir``, ``result``.

    Raises:
        StudyError: A missing file or entry, a duplicate run name, a config
            that does not exist, a claim naming an unknown run or metric, or
            an ``eval_every`` that is not a positive integer.
    """
    if not osp.isfile(path):
        raise StudyError(f'study file not found: {path}')
    try:
        cfg = Config.fromfile(path).to_dict()
    except Exception as err:
        raise StudyError(f'cannot parse study {path}: '
                         f'{type(err).__name__}: {err}') from err
    for key in ('title', 'runs', 'seeds'):
        if key not in cfg:
            raise StudyError(f'{path}: no `{key}`')
    name = osp.splitext(osp.basename(path))[0]
    given_work_dir = work_dir
    work_dir = osp.abspath(work_dir or osp.join('work_dirs', 'studies', name))
    seeds = list(cfg['seeds'])
    if not seeds or len(set(seeds)) != len(seeds) or not all(
            isinstance(s, int) for s in seeds):
        raise StudyError(f'{path}: `seeds` must be distinct integers, got '
                         f'{cfg["seeds"]}')
    shared = dict(cfg.get('cfg_options', {}), **(cfg_options or {}))
    runs, specs = [], []
    for i, run in enumerate(cfg['runs']):
        if not isinstance(run, dict) or not {'name', 'config'} <= set(run):
            raise StudyError(f'{path}: runs[{i}] needs `name` and `config`')
        if any(r['name'] == run['name'] for r in runs):
            raise StudyError(f'{path}: run name "{run["name"]}" appears '
                             'twice')
        if not osp.isfile(run['config']):
            raise StudyError(f'{path}: run "{run["name"]}": config not '
                             f'found: {run["config"]}')
        unknown = set(run) - {'name', 'config', 'cfg_options'}
        if unknown:
            raise StudyError(f'{path}: run "{run["name"]}": unknown keys '
                             f'{sorted(unknown)}')
        runs.append(run)
        for seed in seeds:
            stem = f'{slug(run["name"])}_seed{seed}'
            options = dict(shared, **run.get('cfg_options', {}))
            options['randomness.seed'] = seed
            specs.append(
                dict(
                    study=name,
                    run=run['name'],
                    seed=seed,
                    config=run['config'],
                    cfg_options=_plain(options),
                    init=INIT,
                    work_dir=osp.join(work_dir, slug(run['name']),
                                      f'seed{seed}'),
                    result=osp.join(work_dir, 'results', f'{stem}.json')))
    metrics = list(cfg.get('metrics', ['abs_rel', 'sq_rel', 'rmse', 'a1']))
    for metric in metrics:
        if metric not in METRIC_NAMES:
            raise StudyError(f'{path}: unknown metric "{metric}"; choose '
                             f'from {list(METRIC_NAMES)}')
    eval_every = cfg.get('eval_every')
    if eval_every is not None and (not isinstance(eval_every, int)
                                   or isinstance(eval_every, bool)
                                   or eval_every < 1):
        raise StudyError(f'{path}: `eval_every` must be a positive number '
                         f'of training steps, got {eval_every!r}')
    if eval_every is not None:
        for spec in specs:
            spec['eval_every'] = eval_every
    # Seed-major: every run's first seed, then every run's second, ...: a
    # study stopped half-way (or still running) already holds complete pairs.
    specs.sort(key=lambda spec: seeds.index(spec['seed']))
    claims = list(cfg.get('claims', []))
    names = [run['name'] for run in runs]
    for i, claim in enumerate(claims):
        missing = {'claim', 'better', 'worse', 'subset', 'metric'} - set(claim)
        if missing:
            raise StudyError(f'{path}: claims[{i}] has no {sorted(missing)}')
        for side in ('better', 'worse'):
            if claim[side] not in names:
                raise StudyError(f'{path}: claims[{i}].{side} names no run: '
                                 f'"{claim[side]}" (runs: {names})')
        if claim['metric'] not in METRIC_NAMES:
            raise StudyError(f'{path}: claims[{i}]: unknown metric '
                             f'"{claim["metric"]}"')
        if claim.get('protocol', 'median') not in PROTOCOLS:
            raise StudyError(f'{path}: claims[{i}]: protocol must be one of '
                             f'{list(PROTOCOLS)}')
    return dict(
        name=name,
        path=path,
        title=cfg['title'],
        work_dir=work_dir,
        runs=runs,
        seeds=seeds,
        cfg_options=_plain(shared),
        extra_options=_plain(cfg_options or {}),
        work_dir_option=given_work_dir,
        subsets=cfg.get('subsets'),
        metrics=metrics,
        claims=claims,
        eval_every=eval_every,
        specs=specs)


def run_settings(spec: dict) -> dict:
    """What makes two runs the same run.

    Args:
        spec (dict): A run spec (``load_study(...)['specs']``), a run's
            JSON or its ``study_spec.json``.

    Returns:
        dict: The keys of :data:`SETTINGS` that ``spec`` has: config,
        overrides, how the weights are initialised, and the validation
        interval (where there is one).
    """
    return {key: spec[key] for key in SETTINGS if key in spec}


def check_settings(stored: dict, spec: dict, where: str) -> None:
    """Raise if a stored result or work dir was made with other settings.

    Args:
        stored (dict): The stored run's JSON or ``study_spec.json``.
        spec (dict): The run as the study now asks for it.
        where (str): The file or folder, for the message.

    Raises:
        StudyError: One line naming ``where`` and each setting that
            differs (``train_cfg.max_epochs: 1 -> 2``).
    """
    old, new = run_settings(stored), run_settings(spec)
    if old == new:
        return
    old_options, new_options = old.pop('cfg_options'), new.pop('cfg_options')
    diff = [
        f'{k}: {old.get(k, "<unset>")} -> {new.get(k, "<unset>")}'
        for k in SETTINGS if old.get(k) != new.get(k)
    ] + [
        f'{k}: {old_options.get(k, "<unset>")} -> '
        f'{new_options.get(k, "<unset>")}'
        for k in sorted(set(old_options) | set(new_options))
        if old_options.get(k) != new_options.get(k)
    ]
    raise StudyError(f'{where} was made with other settings ('
                     f'{"; ".join(diff)}); delete it to run again')


def load_result(spec: dict) -> Optional[dict]:
    """The finished run's JSON, or None when it has not finished.

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.

    Returns:
        dict, optional: The run's JSON (``spec['result']``).

    Raises:
        StudyError: The JSON is unreadable or was made with other settings.
    """
    if not osp.isfile(spec['result']):
        return None
    try:
        with open(spec['result']) as f:
            result = json.load(f)
    except (OSError, ValueError) as err:
        raise StudyError(f'cannot read {spec["result"]}: {err}') from err
    check_settings(result, spec, spec['result'])
    return result


def dump_json(obj: Any, path: str) -> None:
    """Write ``obj`` as JSON (indented by 1) to ``path`` atomically
    (:func:`write_text`)."""
    write_text(json.dumps(obj, indent=1), path)


def write_text(text: str, path: str) -> None:
    """Write text to a temporary file beside ``path``, then rename
    (:func:`projects.bevscope.utils.fileio.atomic_open`); the folder is
    made where it is missing."""
    os.makedirs(osp.dirname(osp.abspath(path)), exist_ok=True)
    with atomic_open(path, 'w') as f:
        f.write(text)


def same_run(a: dict, b: dict) -> bool:
    """Whether two settings describe the same training.

    Args:
        a (dict): A run spec or a run's JSON.
        b (dict): Another.

    Returns:
        bool: The same config file (the same real path), every override
        (seed included), the initialisation and the validation interval.
    """
    a, b = run_settings(a), run_settings(b)
    return osp.realpath(a.pop('config')) == osp.realpath(
        b.pop('config')) and (a == b)
