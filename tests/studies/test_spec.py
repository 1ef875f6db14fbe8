"""``projects.bevscope.studies.spec``: study files that cannot be used are
refused in one line; the shipped ones load, seed-major; a stored run made
with other settings is refused naming what differs."""
import json
import re
from pathlib import Path

import pytest

from projects.bevscope.studies import (StudyError, load_result, load_study,
                                       select_specs)
from projects.bevscope.studies.spec import dump_json, run_settings

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'


def test_bad_study_files_are_one_line(tmp_path):
    config = CONFIG
    cases = {
        'no runs': ("title = 'x'\nseeds = [0]\n", 'no `runs`'),
        'missing config':
        ("title = 'x'\nseeds = [0]\n"
         "runs = [dict(name='a', config='configs/nope.py')]\n",
         'config not found: configs/nope.py'),
        'duplicate': ("title = 'x'\nseeds = [0]\n"
                      f"runs = [dict(name='a', config={str(config)!r}),\n"
                      f"        dict(name='a', config={str(config)!r})]\n",
                      'run name "a" appears twice'),
        'claim':
        ("title = 'x'\nseeds = [0, 1]\n"
         f"runs = [dict(name='a', config={str(config)!r})]\n"
         "claims = [dict(claim='c', better='a', worse='b', subset='',\n"
         "               metric='abs_rel')]\n",
         'claims[0].worse names no run'),
        'eval_every': ("title = 'x'\nseeds = [0]\neval_every = 0\n"
                       f"runs = [dict(name='a', config={str(config)!r})]\n",
                       '`eval_every` must be a positive number'),
    }
    for name, (text, message) in cases.items():
        path = tmp_path / f'{name.replace(" ", "_")}.py'
        path.write_text(text)
        with pytest.raises(StudyError, match=re.escape(message)):
            load_study(str(path))
    with pytest.raises(StudyError, match='study file not found'):
        load_study(str(tmp_path / 'none.py'))


@pytest.mark.parametrize(
    'path',
    sorted((ROOT / 'configs' / 'studies').glob('*.py')),
    ids=lambda p: p.name)
def test_every_study_file_loads(path, monkeypatch):
    """The shipped studies name configs that exist and claims that name
    their runs (load_study checks both), with at least 3 seeds."""
    monkeypatch.chdir(ROOT)
    study = load_study(str(path))
    assert len(study['seeds']) >= 3
    assert len(study['specs']) == len(study['runs']) * len(study['seeds'])
    for claim in study['claims']:
        assert claim['better'] != claim['worse']
    # seed-major: every run's first seed, then every run's second, ...
    names = [run['name'] for run in study['runs']]
    got = [(s['seed'], s['run']) for s in study['specs']]
    assert got == [(seed, name) for seed in study['seeds'] for name in names]


def test_a_result_of_other_settings_is_refused(tmp_path):
    """A run's JSON written under one budget is refused when the study asks
    for another, naming the file and each setting that differs."""
    study_file = tmp_path / 'one.py'
    study_file.write_text(f"title = 'x'\nseeds = [0]\n"
                          f"cfg_options = {{'train_cfg.max_epochs': 1}}\n"
                          f"runs = [dict(name='a', config={str(CONFIG)!r})]\n")
    spec, = load_study(str(study_file), str(tmp_path / 'out'))['specs']
    dump_json(dict(run_settings(spec), metrics={}), spec['result'])
    assert json.loads(Path(spec['result']).read_text())['cfg_options'] == {
        'train_cfg.max_epochs': 1,
        'randomness.seed': 0
    }
    assert load_result(spec)['metrics'] == {}
    other, = load_study(
        str(study_file), str(tmp_path / 'out'),
        {'train_cfg.max_epochs': 2})['specs']
    with pytest.raises(StudyError) as err:
        load_result(other)
    message = str(err.value)
    assert '\n' not in message and spec['result'] in message
    assert 'train_cfg.max_epochs: 1 -> 2' in message
    assert 'randomness.seed' not in message  # only what differs


def test_chosen_seeds_and_runs(tmp_path):
    """``select_specs`` (``tools/study.py --seeds/--runs``) keeps exactly
    the chosen seeds and runs, in the study's seed-major order, and
    refuses a seed or run the study does not have, naming it."""
    path = tmp_path / 'two.py'
    path.write_text("title = 'x'\nseeds = [0, 1, 2]\n"
                    f"runs = [dict(name='a', config={str(CONFIG)!r}),\n"
                    f"        dict(name='b', config={str(CONFIG)!r})]\n")
    study = load_study(str(path))

    def chosen(**kw):
        return [(s['run'], s['seed']) for s in select_specs(study, **kw)]

    assert chosen() == [('a', 0), ('b', 0), ('a', 1), ('b', 1), ('a', 2),
                        ('b', 2)]
    assert chosen(seeds=[2]) == [('a', 2), ('b', 2)]
    assert chosen(seeds=[2, 0]) == [('a', 0), ('b', 0), ('a', 2), ('b', 2)]
    assert chosen(runs=['b']) == [('b', 0), ('b', 1), ('b', 2)]
    assert chosen(seeds=[1], runs=['a']) == [('a', 1)]
    with pytest.raises(
            StudyError, match=r"no seed 3 in the study \(seeds: "
            r"\[0, 1, 2\]\)"):
        select_specs(study, seeds=[0, 3])
    with pytest.raises(StudyError, match="no run 'c' in the study"):
        select_specs(study, runs=['c'])
    with pytest.raises(StudyError, match='no run chosen'):
        select_specs(study, runs=[])
