"""A study's Markdown: the runs' JSONs gathered, one table per metric
group and protocol, the claims' verdicts, the learning curves.

:func:`collect` reads the finished runs' JSONs into per-run, per-seed
values; :func:`build_report` writes the table (mean ± sample standard
deviation [min, max] over the seeds) and the claims, and
:func:`build_curves_report` the learning curves of a study with
``eval_every``; :func:`write_report` writes both beside the PNG of the
curves.
"""
import json
import os.path as osp
import shlex
import statistics
from typing import Any, Dict, List, Optional

import numpy as np

from ..visualization.curves import curve_table, plot_panels
from .spec import StudyError, load_result, write_text
from .stats import (DET_METRICS, GROUP_NAMES, LOWER_IS_BETTER, METRIC_NAMES,
                    PROTOCOLS, format_cell, format_diffs, judge, judge_paired,
                    paired, parse_key, summarize)


def collect(study: dict) -> dict:
    """Per run, group, protocol and metric: the seeds' values.

    Returns:
        dict: ``values`` (run -> (group, protocol, metric) -> list of
        floats in seed order), ``by_seed`` (run -> (group, protocol,
        metric) -> seed -> float), ``curves`` (run -> (group, protocol,
        metric) -> seed -> (iterations, values): the validations of a study
        with ``eval_every`` and the final test), ``results`` (the loaded
        JSONs), ``missing`` (``run seed N`` not finished).
    """
    names = [run['name'] for run in study['runs']]
    values: Dict[str, Dict[tuple, List[float]]] = {n: {} for n in names}
    by_seed: Dict[str, Dict[tuple, Dict[int, float]]] = {n: {} for n in names}
    curves: Dict[str, Dict[tuple, Dict[int, tuple]]] = {n: {} for n in names}
    results, missing = [], []
    for spec in study['specs']:
        result = load_result(spec)
        if result is None:
            missing.append(f'{spec["run"]} seed {spec["seed"]}')
            continue
        results.append(result)
        cams = result.get('cam_names', [])
        for key, value in result['metrics'].items():
            parsed = parse_key(key, cams)
            if parsed is not None:
                values[spec['run']].setdefault(parsed, []).append(value)
                by_seed[spec['run']].setdefault(parsed,
                                                {})[spec['seed']] = value
        if 'curve' not in result:
            continue
        points = {p['iter']: p['metrics'] for p in result['curve']}
        points.setdefault(result['iters'], result['metrics'])
        for at in sorted(points):
            for key, value in points[at].items():
                parsed = parse_key(key, cams)
                if parsed is None:
                    continue
                iters, vals = curves[spec['run']].setdefault(
                    parsed, {}).setdefault(spec['seed'], ([], []))
                iters.append(at)
                vals.append(value)
    return dict(
        values=values,
        by_seed=by_seed,
        curves=curves,
        results=results,
        missing=missing)


def _options_text(options: Dict[str, Any]) -> str:
    return ' '.join(f'{k}={json.dumps(v, separators=(",", ":"))}'
                    for k, v in options.items()) or '-'


def _eval_text(study: dict) -> str:
    """``, the test split evaluated every N steps`` or nothing."""
    every = study.get('eval_every')
    return '' if every is None else (
        f', the test split evaluated every {every} steps')


def _command(study: dict) -> str:
    """The command line that runs the study, extra overrides included."""
    words = ['python', 'tools/study.py', study['path']]
    if study['work_dir_option']:
        words += ['--work-dir', study['work_dir_option']]
    if study['extra_options']:
        words.append('--cfg-options')
        words += [
            f'{k}={v if isinstance(v, str) else json.dumps(v)}'
            for k, v in study['extra_options'].items()
        ]
    return ' '.join(shlex.quote(word) for word in words)


def build_report(study: dict, data: Optional[dict] = None) -> str:
    """The study's Markdown: settings, one table per group and protocol,
    the claims, a link to the learning curves where there are some.

    Args:
        study (dict): The output of :func:`load_study`.
        data (dict, optional): :func:`collect` of it. Defaults to None
            (collected here).

    Raises:
        StudyError: No run of the study has finished.
    """
    data = collect(study) if data is None else data
    if not data['results']:
        raise StudyError(f'no run of {study["path"]} has finished (no '
                         f'JSON in {osp.join(study["work_dir"], "results")})')
    values = data['values']
    groups = _groups(study, {key[0] for run in values.values() for key in run})
    seconds = [r['train_seconds'] + r['test_seconds'] for r in data['results']]
    iters = sorted({r['iters'] for r in data['results']})
    threads = sorted({str(r.get('threads')) for r in data['results']})
    lines = [
        f'# {study["title"]}', '',
        f'`{_command(study)}` (the table alone: add `--report-only`).', '',
        f'Seeds {", ".join(map(str, study["seeds"]))} (`randomness.seed`); '
        f'every run: `{_options_text(study["cfg_options"])}`; '
        f'{"/".join(map(str, iters))} training steps per run'
        f'{_eval_text(study)}; initial weights drawn per module name '
        '(one seed starts every run\'s shared modules alike). '
        f'{len(data["results"])} of {len(study["specs"])} runs finished, '
        f'{statistics.mean(seconds):.0f} s each on average (train + test, '
        f'{"/".join(threads)} thread(s) per run).'
    ]
    if data['missing']:
        lines.append(f'Not finished: {", ".join(data["missing"])}.')
    lines += [
        '', 'Each cell: mean ± sample standard deviation (n - 1) '
        '[min, max] over the seeds.', '', '| run | config | own options |',
        '|---|---|---|'
    ]
    for run in study['runs']:
        lines.append(f'| {run["name"]} | `{run["config"]}` | '
                     f'{_options_text(run.get("cfg_options", {}))} |')
    for group in groups:
        metrics = list(DET_METRICS) if group == 'detection' else (
            study['metrics'])
        arrows = {m: '↓' if m in LOWER_IS_BETTER else '↑' for m in metrics}
        for protocol, protocol_name in PROTOCOLS.items():
            rows = []
            for run in study['runs']:
                run_values = values[run['name']]
                cells = [
                    run_values.get((group, protocol, metric))
                    for metric in metrics
                ]
                if not any(cells):
                    continue
                seeds = max(len(c) for c in cells if c)
                rows.append(f'| {run["name"]} | {seeds} | ' + ' | '.join(
                    format_cell(summarize(c) if c else None)
                    for c in cells) + ' |')
            if not rows:
                continue
            heading = GROUP_NAMES.get(group, group)
            if group != 'detection':
                heading = f'{heading}, {protocol_name}'
            lines += [
                '', f'## {heading}', '', '| run | seeds | ' +
                ' | '.join(f'{METRIC_NAMES[m]} {arrows[m]}'
                           for m in metrics) + ' |',
                '|---|---|' + '---|' * len(metrics), *rows
            ]
    if study['claims']:
        lines += [
            '', '## Claims', '',
            'Held: every seed of the first run beats every seed of the '
            'second; not held: the reverse; otherwise within the spread. '
            'Paired: the difference (second - first) of the two runs of '
            'each seed, mean [min, max] over the seeds; held (paired) when '
            'every seed\'s has the claimed sign, not held (paired) when '
            'every one has the other, mixed otherwise.', '',
            '| claim | compared | metric | means | verdict | paired '
            'difference | paired verdict |', '|---|---|---|---|---|---|---|'
        ]
        for claim in study['claims']:
            verdicts = judge_claim(claim, data)
            lines.append(f'| {claim["claim"]} | {claim["better"]} vs '
                         f'{claim["worse"]} | {_claim_where(claim)} | '
                         f'{verdicts["means"]} | {verdicts["verdict"]} | '
                         f'{verdicts["paired_diff"]} | '
                         f'{verdicts["paired"]} |')
    if any(data['curves'].values()):
        stem = study['name']
        lines += [
            '', '## Learning curves', '',
            f'Abs Rel every {study["eval_every"]} steps (`eval_every`), per '
            f'metric group and protocol, and the claims\' paired '
            f'differences at each: [{stem}_curves.md]({stem}_curves.md).', '',
            f'![Abs Rel against training steps]({stem}_curves.png)'
        ]
    return '\n'.join(lines) + '\n'


def _claim_key(claim: dict) -> tuple:
    """(group, protocol, metric) of a claim."""
    return claim['subset'], claim.get('protocol', 'median'), claim['metric']


def _claim_where(claim: dict) -> str:
    """A claim's metric, group and protocol in words."""
    group, protocol, metric = _claim_key(claim)
    where = f'{METRIC_NAMES[metric]}, {GROUP_NAMES.get(group, group)}'
    if group != 'detection':
        where += f', {PROTOCOLS[protocol]}'
    return where


def judge_claim(claim: dict, data: dict) -> dict:
    """A claim's means and verdicts from :func:`collect`'s data.

    Returns:
        dict: ``means`` ('better vs worse' means), ``verdict``
        (:func:`judge`), ``paired_diff`` (:func:`format_diffs`) and
        ``paired`` (:func:`judge_paired`); ``'-'`` and 'not measured (no
        results)' where a side has none.
    """
    key = _claim_key(claim)
    sides = [data['values'][claim[s]].get(key) for s in ('better', 'worse')]
    if not all(sides):
        none = 'not measured (no results)'
        return dict(means='-', verdict=none, paired_diff='-', paired=none)
    better, worse = map(summarize, sides)
    diffs = paired(*(data['by_seed'][claim[s]][key]
                     for s in ('better', 'worse')))
    return dict(
        means=f'{better["mean"]:.3f} vs {worse["mean"]:.3f}',
        verdict=judge(better, worse, claim['metric']),
        paired_diff=format_diffs(diffs),
        paired=judge_paired(diffs, claim['metric']))


def _groups(study: dict, present: set) -> List[str]:
    """The metric groups to tabulate: the study's ``subsets`` or every
    group reported, the known ones first."""
    known = [g for g in GROUP_NAMES if g in present]
    return study['subsets'] if study['subsets'] is not None else (
        known + sorted(present - set(known)))


def _curve_panels(study: dict, data: dict, metric: str) -> Dict[str, dict]:
    """Heading -> run -> one (iterations, values) curve per seed, for each
    group and protocol with curves of ``metric``."""
    present = {key[0] for run in data['curves'].values() for key in run}
    panels = {}
    for group in _groups(study, present):
        for protocol, protocol_name in PROTOCOLS.items():
            runs = {}
            for run in study['runs']:
                seeds = data['curves'][run['name']].get(
                    (group, protocol, metric), {})
                if seeds:
                    runs[run['name']] = [
                        (np.array(it, dtype=float), np.array(v, dtype=float))
                        for it, v in (seeds[s] for s in sorted(seeds))
                    ]
            if runs:
                heading = GROUP_NAMES.get(group, group)
                if group != 'detection':
                    heading = f'{heading}, {protocol_name}'
                panels[heading] = runs
    return panels


def build_curves_report(study: dict, data: dict) -> str:
    """The learning curves' Markdown: Abs Rel per validation (a table per
    group and protocol), then each claim's paired differences per
    validation."""
    lines = [
        f'# {study["title"]}: learning curves', '',
        f'The test split evaluated every {study["eval_every"]} training '
        f'steps and at the end (`{_command(study)}`); each cell: mean '
        '[min, max] over the seeds at the steps all of them reached. '
        f'Back to the table: [{study["name"]}.md]({study["name"]}.md).', '',
        f'![Abs Rel against training steps]({study["name"]}_curves.png)'
    ]
    for heading, runs in _curve_panels(study, data, 'abs_rel').items():
        lines += ['', f'## Abs Rel ↓, {heading}', '', curve_table(runs)]
    if study['claims']:
        lines += [
            '', '## Claims over training', '',
            'Per validation: each run\'s mean over the seeds, the paired '
            'difference (second - first; seeds both runs reached) and its '
            'verdict.'
        ]
    for claim in study['claims']:
        key = _claim_key(claim)
        sides = [
            data['curves'][claim[s]].get(key, {}) for s in ('better', 'worse')
        ]
        at = [{
            seed: dict(zip(*points))
            for seed, points in side.items()
        } for side in sides]
        steps = sorted(
            {i
             for side in at
             for points in side.values()
             for i in points})
        lines += [
            '', f'### {claim["claim"]}', '',
            f'{claim["better"]} vs {claim["worse"]}, {_claim_where(claim)}',
            '', '| iteration | means | paired difference | paired verdict |',
            '|---|---|---|---|'
        ]
        for step in steps:
            values = [{
                s: p[step]
                for s, p in side.items() if step in p
            } for side in at]
            if not all(values):
                continue
            diffs = paired(*values)
            means = ' vs '.join(f'{statistics.mean(v.values()):.3f}'
                                for v in values)
            lines.append(f'| {step} | {means} | {format_diffs(diffs)} | '
                         f'{judge_paired(diffs, claim["metric"])} |')
    return '\n'.join(lines) + '\n'


def write_report(study: dict) -> str:
    """Write ``WORK_DIR/<study>.md`` atomically, and where the runs have
    curves ``<study>_curves.md`` and ``<study>_curves.png`` beside it
    (Abs Rel against training steps: a panel per metric group and
    protocol, each run's mean line and min-max band over the seeds);
    return the table's path."""
    data = collect(study)
    path = osp.join(study['work_dir'], f'{study["name"]}.md')
    write_text(build_report(study, data), path)
    if any(data['curves'].values()):
        stem = osp.join(study['work_dir'], f'{study["name"]}_curves')
        write_text(build_curves_report(study, data), f'{stem}.md')
        plot_panels(
            _curve_panels(study, data, 'abs_rel'), f'{stem}.png', 'Abs Rel')
    return path
