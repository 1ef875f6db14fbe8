"""``tools/study.py``: a tiny study (2 configs x 2 seeds x 2 steps, the
test split evaluated after every step) on the test world, its table, its
paired verdicts and its learning curves checked against the per-run JSONs;
paired runs (one seed: the same samples, the same initial weights of the
shared modules); the Slurm path through submitit's local executor."""
import contextlib
import importlib.util
import io
import json
import re
import statistics
from pathlib import Path

import pytest
import torch
from mmengine.hooks import Hook

import study_configs

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location('study_tool',
                                              ROOT / 'tools' / 'study.py')
study_tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study_tool)

STUDY = """
title = 'Tiny study'
seeds = [0, 1]
eval_every = 1
cfg_options = {{'train_cfg.max_epochs': 1}}
runs = [
    dict(name='bev', config={bev!r}),
    dict(name='camera-only', config={cam!r},
         cfg_options={{'model.photometric_loss.alpha': 0.8}}),
]
claims = [
    dict(claim='BEV helps', better='bev', worse='camera-only', subset='',
         metric='abs_rel', protocol='scale_aware'),
]
"""
RUNS = ('bev', 'camera-only')
SEEDS = (0, 1)
GROUPS = {
    '': 'All samples',
    'dynamic': 'Dynamic subset',
    'moving_objects': 'Moving objects'
}
COLUMNS = {
    'Abs Rel ↓': 'abs_rel',
    'Sq Rel ↓': 'sq_rel',
    'RMSE ↓': 'rmse',
    'a1 ↑': 'a1'
}
CELL = re.compile(r'^(-?[\d.]+) ± ([\d.]+) \[(-?[\d.]+), (-?[\d.]+)\]$')
DIFF = re.compile(r'^([-+][\d.]+) \[([-+][\d.]+), ([-+][\d.]+)\]$')
BAND = re.compile(r'^([\d.]+) \[([\d.]+), ([\d.]+)\]$')


def run_study(*args):
    """``tools/study.py ARGS`` in this process (each run is a process of
    its own); returns what it printed."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        study_tool.main([str(arg) for arg in args])
    return out.getvalue()


@pytest.fixture(scope='module')
def tiny_study(synthetic_infos, tmp_path_factory):
    """The tiny study, run once with 2 jobs: (study file, work dir, run)."""
    tmp = tmp_path_factory.mktemp('study')
    bev, cam = study_configs.write_configs(tmp, synthetic_infos)
    study = tmp / 'tiny.py'
    study.write_text(STUDY.format(bev=str(bev), cam=str(cam)))
    work_dir = tmp / 'out'
    try:
        printed = run_study(study, '--work-dir', work_dir, '--jobs', 2)
    except SystemExit as err:
        logs = [log.read_text()[-2000:] for log in work_dir.rglob('study.log')]
        pytest.fail(f'{err.code}\n' + '\n'.join(logs))
    return study, work_dir, printed


def metric_values(work_dir):
    """(run, group, protocol, metric) -> values over the seeds, read from
    the JSONs without the tool's parser."""
    values = {}
    for run in RUNS:
        for seed in SEEDS:
            data = json.loads(
                (work_dir / 'results' / f'{run}_seed{seed}.json').read_text())
            assert data['seed'] == seed and data['run'] == run
            for key, value in data['metrics'].items():
                parts = key.split('/')[1:]
                protocol = 'median'
                if parts[0] == 'scale_aware':
                    protocol, parts = 'scale_aware', parts[1:]
                if parts[0].startswith('CAM_'):
                    continue
                group = '/'.join(parts[:-1])
                values.setdefault((run, group, protocol, parts[-1]),
                                  []).append(value)
    return values


def tables(markdown):
    """Heading -> {run: {column: cell}} of the study's Markdown."""
    out, heading = {}, None
    header = None
    for line in markdown.splitlines():
        if line.startswith(('## ', '### ')):
            heading, header = line.split(' ', 1)[1], None
            out[heading] = {}
        elif heading and line.startswith('|') and '---' not in line:
            cells = [c.strip() for c in line.strip('|').split('|')]
            if header is None:
                header = cells
            else:
                out[heading][cells[0]] = dict(zip(header[1:], cells[1:]))
    return out


def test_table_matches_the_run_jsons(tiny_study):
    study, work_dir, printed = tiny_study
    for i in range(1, 5):
        assert f'run {i} of 4 done' in printed, printed
    assert 'ETA' in printed
    markdown = (work_dir / 'tiny.md').read_text()
    assert markdown.startswith('# Tiny study\n')
    values = metric_values(work_dir)
    parsed = tables(markdown)
    checked, discriminating = 0, 0
    for group, heading in GROUPS.items():
        for protocol, name in (('median', 'median scaling'), ('scale_aware',
                                                              'scale-aware')):
            if (RUNS[0], group, protocol, 'abs_rel') not in values:
                assert f'{heading}, {name}' not in parsed
                continue
            table = parsed[f'{heading}, {name}']
            assert list(table) == list(RUNS)
            for run in RUNS:
                row = table[run]
                assert list(row) == ['seeds', *COLUMNS]
                assert row['seeds'] == '2'
                for column, metric in COLUMNS.items():
                    seeds = values[(run, group, protocol, metric)]
                    assert len(seeds) == 2
                    match = CELL.match(row[column])
                    assert match, row[column]
                    mean, std, low, high = map(float, match.groups())
                    assert mean == pytest.approx(
                        statistics.mean(seeds), abs=6e-4)
                    assert std == pytest.approx(
                        statistics.stdev(seeds), abs=6e-4)
                    assert low == pytest.approx(min(seeds), abs=6e-4)
                    assert high == pytest.approx(max(seeds), abs=6e-4)
                    checked += 1
                    if statistics.stdev(seeds) - statistics.pstdev(
                            seeds) > 2e-3:
                        discriminating += 1
    assert checked >= 16
    # the seeds really differ, so a population std (or one seed counted
    # twice) would have failed the comparison above
    assert discriminating > 0

    claim = parsed['Claims']['BEV helps']
    bev, cam = (values[(run, '', 'scale_aware', 'abs_rel')] for run in RUNS)
    if max(bev) < min(cam):
        expected = 'held'
    elif max(cam) < min(bev):
        expected = 'not held'
    else:
        expected = 'within the spread'
    assert claim['verdict'] == expected
    # paired: seed by seed (values are in seed order), camera-only - BEV
    diffs = [c - b for b, c in zip(bev, cam)]
    match = DIFF.match(claim['paired difference'])
    assert match, claim
    mean, low, high = map(float, match.groups())
    assert mean == pytest.approx(statistics.mean(diffs), abs=6e-4)
    assert (low, high) == pytest.approx((min(diffs), max(diffs)), abs=6e-4)
    if all(d > 0 for d in diffs):
        expected = 'held (paired)'
    elif all(d < 0 for d in diffs):
        expected = 'not held (paired)'
    else:
        expected = 'mixed (paired)'
    assert claim['paired verdict'] == expected


def test_finished_runs_are_not_run_again(tiny_study):
    study, work_dir, _ = tiny_study
    table = (work_dir / 'tiny.md').read_text()
    (work_dir / 'tiny.md').unlink()
    printed = run_study(study, '--work-dir', work_dir, '--report-only')
    assert (work_dir / 'tiny.md').read_text() == table
    # the table is printed, then where it is
    assert printed == f'{table}\n[study] table: {work_dir / "tiny.md"}\n'

    # an interrupted run resumes from its checkpoint instead of retraining
    checkpoint = work_dir / 'bev' / 'seed1' / 'epoch_1.pth'
    written = checkpoint.stat().st_mtime_ns
    before = json.loads((work_dir / 'results' / 'bev_seed1.json').read_text())
    (work_dir / 'results' / 'bev_seed1.json').unlink()
    printed = run_study(study, '--work-dir', work_dir)
    assert '3 already finished, 0 reused from other studies; 1 to run' in (
        printed)
    assert 'run 4 of 4: bev seed 1' in printed
    after = json.loads((work_dir / 'results' / 'bev_seed1.json').read_text())
    assert checkpoint.stat().st_mtime_ns == written
    assert after['iters'] == before['iters']
    assert after['metrics'] == pytest.approx(before['metrics'], rel=1e-6)


def test_identical_runs_are_shared_between_studies(tiny_study):
    """A second study beside the first copies the identical runs (same
    config, overrides and seed) and trains only what differs; with
    ``--no-reuse`` nothing is copied."""
    study, work_dir, _ = tiny_study
    text = study.read_text()
    # 'bev' is the same run under another name; 'camera-only' loses its
    # override, so it is another run and must not be copied
    other = study.parent / 'other.py'
    other.write_text(
        text.replace("name='bev'", "name='bev again'").replace(
            "cfg_options={'model.photometric_loss.alpha': 0.8}",
            "cfg_options={'model.photometric_loss.alpha': 0.7}").replace(
                'better=\'bev\'', 'better=\'bev again\''))
    assert "name='bev again'" in other.read_text()
    other_dir = work_dir.parent / 'other'
    loaded = study_tool.load_study(str(other), str(other_dir))
    reuse_root = str(work_dir.parent)
    copied = [
        spec['run'] for spec in loaded['specs']
        if study_tool.reuse_result(spec, reuse_root)
    ]
    assert copied == ['bev again', 'bev again']
    for seed in SEEDS:
        source = json.loads(
            (work_dir / 'results' / f'bev_seed{seed}.json').read_text())
        copy = json.loads(
            (other_dir / 'results' / f'bev_again_seed{seed}.json').read_text())
        assert copy['run'] == 'bev again' and copy['study'] == 'other'
        assert copy['metrics'] == source['metrics']
        assert copy['cfg_options'] == source['cfg_options']
        assert copy['reused_from'].endswith(f'bev_seed{seed}.json')
    assert not (other_dir / 'results' / 'camera-only_seed0.json').exists()

    # a third study copies from the original, never from a copy
    third = study_tool.load_study(str(other), str(work_dir.parent / 'third'))
    assert study_tool.reuse_result(third['specs'][0], reuse_root)
    source = json.loads((work_dir.parent / 'third' / 'results' /
                         'bev_again_seed0.json').read_text())['reused_from']
    assert source.startswith(('../../out/', '..\\..\\out\\'))


def test_changed_settings_are_refused(tiny_study):
    study, work_dir, _ = tiny_study
    with pytest.raises(SystemExit) as exit_:
        run_study(study, '--work-dir', work_dir, '--report-only',
                  '--cfg-options', 'train_cfg.max_epochs=2')
    message = str(exit_.value.code)
    assert message.startswith('error: ') and '\n' not in message
    assert 'train_cfg.max_epochs: 1 -> 2' in message
    assert 'bev_seed0.json' in message


@pytest.mark.parametrize(
    'better, worse, metric, verdict',
    [
        ((0.20, 0.22), (0.25, 0.30), 'abs_rel', 'held'),
        ((0.25, 0.30), (0.20, 0.22), 'abs_rel', 'not held'),
        ((0.20, 0.26), (0.25, 0.30), 'abs_rel', 'within the spread'),
        ((0.70, 0.75), (0.60, 0.65), 'a1', 'held'),  # higher is better
        ((0.60, 0.65), (0.70, 0.75), 'a1', 'not held'),
        ((0.20, ), (0.30, ), 'abs_rel', 'not measured (fewer than 2 seeds)'),
    ])
def test_claim_verdicts(better, worse, metric, verdict):
    summary = [study_tool.summarize(list(v)) for v in (better, worse)]
    assert study_tool.judge(*summary, metric) == verdict


@pytest.mark.parametrize(
    'diffs, metric, verdict',
    [
        ((0.01, 0.002, 0.03), 'abs_rel', 'held (paired)'),
        ((-0.01, -0.002), 'abs_rel', 'not held (paired)'),
        ((0.01, -0.002, 0.03), 'abs_rel', 'mixed (paired)'),
        ((0.01, 0.0), 'abs_rel', 'mixed (paired)'),  # a tie is no win
        ((-0.02, -0.01), 'a1', 'held (paired)'),  # higher is better
        ((0.02, 0.01), 'a1', 'not held (paired)'),
        ((0.05, ), 'abs_rel', 'not measured (fewer than 2 paired seeds)'),
    ])
def test_paired_verdicts(diffs, metric, verdict):
    assert study_tool.judge_paired(list(diffs), metric) == verdict


def test_paired_differences_match_seeds():
    """Only seeds both runs finished are paired, seed with seed; the
    ranges of the two runs overlap (within the spread) while every seed's
    difference has the claimed sign (held, paired)."""
    better = {0: 0.20, 1: 0.30, 2: 0.25, 3: 0.10}
    worse = {0: 0.22, 1: 0.31, 2: 0.27}
    diffs = study_tool.paired(better, worse)
    assert diffs == pytest.approx([0.02, 0.01, 0.02])
    assert study_tool.format_diffs(diffs) == '+0.017 [+0.010, +0.020]'
    summary = [study_tool.summarize(list(v.values())) for v in (better, worse)]
    assert study_tool.judge(*summary, 'abs_rel') == 'within the spread'
    assert study_tool.judge_paired(diffs, 'abs_rel') == 'held (paired)'


def test_bad_study_files_are_one_line(tmp_path):
    config = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'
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
        with pytest.raises(study_tool.StudyError, match=re.escape(message)):
            study_tool.load_study(str(path))
    with pytest.raises(study_tool.StudyError, match='study file not found'):
        study_tool.load_study(str(tmp_path / 'none.py'))


@pytest.mark.parametrize(
    'path',
    sorted((ROOT / 'configs' / 'studies').glob('*.py')),
    ids=lambda p: p.name)
def test_every_study_file_loads(path, monkeypatch):
    """The shipped studies name configs that exist and claims that name
    their runs (load_study checks both), with at least 3 seeds."""
    monkeypatch.chdir(ROOT)
    study = study_tool.load_study(str(path))
    assert len(study['seeds']) >= 3
    assert len(study['specs']) == len(study['runs']) * len(study['seeds'])
    for claim in study['claims']:
        assert claim['better'] != claim['worse']
    # seed-major: every run's first seed, then every run's second, ...
    names = [run['name'] for run in study['runs']]
    got = [(s['seed'], s['run']) for s in study['specs']]
    assert got == [(seed, name) for seed in study['seeds'] for name in names]


def test_detection_metrics_are_tabulated(tmp_path):
    """NuScenesMetric's mAP and NDS get a table of their own (mean, std,
    range over the seeds) and can be claimed on; per-class APs do not."""
    study_file = tmp_path / 'det.py'
    study_file.write_text(f"""
title = 'Detection'
seeds = [0, 1, 2]
runs = [
    dict(name='joint', config={str(ROOT / 'configs' /
                                   'bevscope_bevformer_det_synthetic.py')!r}),
    dict(name='det only', config={str(
        ROOT / 'configs' / 'bevscope_bevformer_det-only_synthetic.py')!r}),
]
claims = [
    dict(claim='joint helps', better='joint', worse='det only',
         subset='detection', metric='NDS'),
]
""")
    study = study_tool.load_study(str(study_file), str(tmp_path / 'out'))
    det = 'NuScenes metric/pred_instances_3d_NuScenes/'
    values = {
        'joint': ([0.10, 0.14, 0.12], [0.30, 0.34, 0.35]),
        'det only': ([0.05, 0.09, 0.02], [0.20, 0.25, 0.22]),
    }
    for spec in study['specs']:
        mAP, nds = (v[spec['seed']] for v in values[spec['run']])
        study_tool._dump_atomic(
            dict(
                study_tool._settings(spec),
                study=spec['study'],
                run=spec['run'],
                seed=spec['seed'],
                iters=2,
                threads=1,
                train_seconds=1.0,
                test_seconds=1.0,
                cam_names=['CAM_FRONT'],
                metrics={
                    'depth/abs_rel': 0.2,
                    'depth/CAM_FRONT/abs_rel': 0.3,
                    det + 'mAP': mAP,
                    det + 'NDS': nds,
                    det + 'car_AP_dist_1.0': 0.9,
                }), spec['result'])
    run_study(study_file, '--work-dir', tmp_path / 'out', '--report-only')
    parsed = tables((tmp_path / 'out' / 'det.md').read_text())
    table = parsed['Detection (NuScenesMetric, all classes)']
    for run, (mAP, nds) in values.items():
        for name, seeds in (('mAP ↑', mAP), ('NDS ↑', nds)):
            mean, std, low, high = map(float,
                                       CELL.match(table[run][name]).groups())
            assert mean == pytest.approx(statistics.mean(seeds), abs=6e-4)
            assert std == pytest.approx(statistics.stdev(seeds), abs=6e-4)
            assert (low, high) == (min(seeds), max(seeds))
        assert list(table[run]) == ['seeds', 'mAP ↑', 'NDS ↑']
    assert parsed['Claims']['joint helps']['verdict'] == 'held'
    assert 'car_AP' not in (tmp_path / 'out' / 'det.md').read_text()


def test_learning_curves(tiny_study):
    """With ``eval_every = 1`` every run evaluated the test split after each
    of its 2 steps; the last validation saw the model the final test saw,
    so it scores the same; the curves' table and picture follow the
    JSONs."""
    study, work_dir, _ = tiny_study
    curves = {}
    for run in RUNS:
        for seed in SEEDS:
            data = json.loads(
                (work_dir / 'results' / f'{run}_seed{seed}.json').read_text())
            assert data['eval_every'] == 1 and data['iters'] == 2
            assert [p['iter'] for p in data['curve']] == [1, 2]
            last = data['curve'][-1]['metrics']
            assert 'depth/scale_aware/dynamic/abs_rel' in last
            assert not any('CAM_' in key for key in last)
            # the same weights on the same split: equal up to the order of
            # float sums (the same code: bitwise in practice)
            for key, value in last.items():
                assert value == pytest.approx(data['metrics'][key], rel=1e-6)
            curves[run, seed] = data['curve']
    markdown = (work_dir / 'tiny.md').read_text()
    assert '[tiny_curves.md](tiny_curves.md)' in markdown
    assert '![Abs Rel against training steps](tiny_curves.png)' in markdown
    parsed = tables((work_dir / 'tiny_curves.md').read_text())
    for group, heading in GROUPS.items():
        for protocol, name in (('median', 'median scaling'), ('scale_aware',
                                                              'scale-aware')):
            key = '/'.join(
                p for p in ('depth',
                            'scale_aware' if protocol == 'scale_aware' else '',
                            group, 'abs_rel') if p)
            table = parsed[f'Abs Rel ↓, {heading}, {name}']
            assert list(table) == ['1', '2']
            for step, row in table.items():
                for run in RUNS:
                    seeds = [
                        curves[run, s][int(step) - 1]['metrics'][key]
                        for s in SEEDS
                    ]
                    mean, low, high = map(float, BAND.match(row[run]).groups())
                    assert mean == pytest.approx(
                        statistics.mean(seeds), abs=6e-4)
                    assert (low, high) == pytest.approx(
                        (min(seeds), max(seeds)), abs=6e-4)
    claim = parsed['BEV helps']
    assert list(claim) == ['1', '2']
    # the claim at the last step is the final table's paired difference
    final = tables(markdown)['Claims']['BEV helps']
    assert claim['2']['paired difference'] == final['paired difference']
    assert claim['2']['paired verdict'] == final['paired verdict']
    # one panel per group (dense GT ones too) and protocol, two to a row
    # (120 dpi, 6.4 x 4 in each)
    panels = [h for h in parsed if h.startswith('Abs Rel ↓, ')]
    assert len(panels) >= 2 * len(GROUPS)
    import matplotlib.image
    image = matplotlib.image.imread(str(work_dir / 'tiny_curves.png'))
    rows = -(-len(panels) // 2)
    assert image.shape[:2] == (rows * 480, 2 * 768)


class StopTraining(Exception):
    """Raised by :class:`InitialWeights` once it has the weights."""


class InitialWeights(Hook):
    """Keeps the weights training starts from and the training sampler's
    order of 8 epochs, then stops the run."""
    priority = 'LOWEST'

    def before_train(self, runner):
        self.state = {
            k: v.detach().clone()
            for k, v in runner.model.state_dict().items()
        }
        sampler = runner.train_dataloader.sampler
        self.order = []
        for epoch in range(8):
            sampler.set_epoch(epoch)
            self.order.append(list(sampler))
        raise StopTraining


def initial_weights(spec, paired=True):
    """Build the run's Runner as the study does, train until the first step
    would start; return (state dict, sample order of 8 epochs)."""
    from mmengine.runner import Runner
    cfg = study_tool.run_config(spec)
    if not paired:
        cfg.custom_hooks = [
            h for h in cfg.custom_hooks if h['type'] != 'PairedInitHook'
        ]
    runner = Runner.from_cfg(cfg)
    hook = InitialWeights()
    runner.register_hook(hook)
    with pytest.raises(StopTraining):
        runner.train()
    return hook.state, hook.order


SHARED = ('backbone.', 'pose_net.', 'depth_head.upconvs',
          'depth_head.disp_convs')


def test_one_seed_pairs_the_variants(tiny_study, tmp_path):
    """One seed: the BEVFormer and camera-only runs see the training
    samples in the same order and start the modules they share (backbone,
    pose net, depth decoder) from the same weights; without
    PairedInitHook they would not; another seed draws other weights and
    another order."""
    study, _, _ = tiny_study
    loaded = study_tool.load_study(str(study), str(tmp_path))
    specs = {(s['run'], s['seed']): s for s in loaded['specs']}
    bev, bev_order = initial_weights(specs['bev', 0])
    cam, cam_order = initial_weights(specs['camera-only', 0])
    assert bev_order == cam_order
    shared = [
        k for k in bev
        if k.startswith(SHARED) and k in cam and k.endswith(('weight', 'bias'))
    ]
    assert sum(k.startswith('pose_net.') for k in shared) > 20
    assert sum(k.startswith('depth_head.upconvs') for k in shared) > 10
    for key in shared:
        assert torch.equal(bev[key], cam[key]), key
    assert 'bev_encoder.bev_queries.weight' in bev
    assert not any(k.startswith('bev_encoder.') for k in cam)

    bev_plain, _ = initial_weights(specs['bev', 0], paired=False)
    cam_plain, _ = initial_weights(specs['camera-only', 0], paired=False)
    differ = [k for k in shared if not torch.equal(bev_plain[k], cam_plain[k])]
    assert any(k.startswith('pose_net.') for k in differ)

    other, other_order = initial_weights(specs['bev', 1])
    assert other_order != bev_order
    drawn = [k for k in shared if bev[k].std() > 0]  # not constant-filled
    assert drawn and not any(torch.equal(bev[k], other[k]) for k in drawn)


def test_submitit_launcher_collects_the_same_json(tiny_study, tmp_path):
    """``--launcher submitit-local`` (the Slurm path: a submitit job per
    run, here with submitit's local executor) writes the JSON a local run
    writes: the same settings, the same metrics (a deterministic run)."""
    pytest.importorskip('submitit')
    study, work_dir, _ = tiny_study
    one = study.parent / 'one.py'
    one.write_text(study.read_text().replace('seeds = [0, 1]', 'seeds = [0]'))
    printed = run_study(one, '--work-dir', tmp_path / 'one', '--no-reuse',
                        '--launcher', 'submitit-local', '--gpus', '0',
                        '--cpus', '1', '--time', '20', '--mem', '4')
    assert '2 to run, a submitit-local job each' in printed
    assert re.search(r'run 1 of 2: bev seed 0 \(local job \d+', printed)
    assert 'run 2 of 2 done' in printed
    for run in RUNS:
        local = json.loads(
            (work_dir / 'results' / f'{run}_seed0.json').read_text())
        job = json.loads(
            (tmp_path / 'one' / 'results' / f'{run}_seed0.json').read_text())
        assert study_tool._settings(job) == study_tool._settings(local)
        assert job['metrics'] == local['metrics']
        assert job['curve'] == local['curve']
        folder = tmp_path / 'one' / study_tool._slug(run) / 'seed0'
        assert list((folder / 'submitit').glob('*_result.pkl'))
        assert 'Epoch(test)' in (folder / 'study.log').read_text()
