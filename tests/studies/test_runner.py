"""``projects.bevscope.studies.runner`` on the tiny study (2 configs x 2
seeds x 2 steps, the test split evaluated after every step, trained once by
the ``tiny_study`` fixture): its table, paired verdicts and learning
curves checked against the per-run JSONs; finished runs not run again,
identical runs shared between studies; paired runs (one seed: the same
samples, the same initial weights of the shared modules); the Slurm path
through submitit's local executor; a run killed in the middle resumes and
ends as if it had never been stopped."""
import json
import re
import statistics

import pytest
import torch
from mmengine.hooks import Hook

from projects.bevscope.studies import (load_study, reuse_result, run_config,
                                       run_settings, slug, write_report)
import study_configs
from study_configs import EPOCHS, RUNS, SEEDS, STEPS, tables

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


def metric_values(work_dir):
    """(run, group, protocol, metric) -> values over the seeds, read from
    the JSONs without the package's parser."""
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
    study_file, work_dir, _ = tiny_study
    study = load_study(str(study_file), str(work_dir))
    table = (work_dir / 'tiny.md').read_text()
    (work_dir / 'tiny.md').unlink()
    assert write_report(study) == str(work_dir / 'tiny.md')
    assert (work_dir / 'tiny.md').read_text() == table

    # a run whose JSON is missing resumes from its last checkpoint (that
    # of its last epoch: nothing left to train) instead of retraining
    checkpoint = work_dir / 'bev' / 'seed1' / f'epoch_{EPOCHS}.pth'
    written = checkpoint.stat().st_mtime_ns
    before = json.loads((work_dir / 'results' / 'bev_seed1.json').read_text())
    (work_dir / 'results' / 'bev_seed1.json').unlink()
    # other seeds or runs chosen (--seeds, --runs): nothing to run
    for chosen in (dict(seeds=[0]), dict(runs=['camera-only']),
                   dict(seeds=[0, 1], runs=['camera-only'])):
        printed = study_configs.run_study(study, study_file.parent, **chosen)
        assert printed.startswith(
            '[study] tiny: 2 runs of 4 (the chosen seeds and runs) (2 '
            'configs x 2 seeds), 2 already finished, 0 reused from other '
            'studies; 0 to run'), printed
        assert not (work_dir / 'results' / 'bev_seed1.json').exists()
    printed = study_configs.run_study(study, study_file.parent)
    assert '3 already finished, 0 reused from other studies; 1 to run' in (
        printed)
    assert 'run 4 of 4: bev seed 1' in printed
    after = json.loads((work_dir / 'results' / 'bev_seed1.json').read_text())
    assert checkpoint.stat().st_mtime_ns == written
    assert after['iters'] == before['iters']
    assert after['metrics'] == pytest.approx(before['metrics'], rel=1e-6)
    write_report(study)  # of the runs as they are now, for the other tests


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
    loaded = load_study(str(other), str(other_dir))
    reuse_root = str(work_dir.parent)
    copied = [
        spec['run'] for spec in loaded['specs']
        if reuse_result(spec, reuse_root)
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
    third = load_study(str(other), str(work_dir.parent / 'third'))
    assert reuse_result(third['specs'][0], reuse_root)
    source = json.loads((work_dir.parent / 'third' / 'results' /
                         'bev_again_seed0.json').read_text())['reused_from']
    assert source.startswith(('../../out/', '..\\..\\out\\'))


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
            assert data['eval_every'] == 1 and data['iters'] == STEPS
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
    cfg = run_config(spec)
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


def test_one_seed_pairs_the_variants(tiny_study, tmp_path, monkeypatch):
    """One seed: the BEVFormer and camera-only runs see the training
    samples in the same order and start the modules they share (backbone,
    pose net, depth decoder) from the same weights; without
    PairedInitHook they would not; another seed draws other weights and
    another order."""
    study, _, _ = tiny_study
    monkeypatch.syspath_prepend(str(study.parent))  # the configs' kill_hook
    loaded = load_study(str(study), str(tmp_path))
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
    """``launcher='submitit-local'`` (the Slurm path: a submitit job per
    run, here with submitit's local executor) writes the JSON a local run
    writes: the same settings, the same metrics (a deterministic run)."""
    pytest.importorskip('submitit')
    study, work_dir, _ = tiny_study
    one = study.parent / 'one.py'
    one.write_text(study.read_text().replace('seeds = [0, 1]', 'seeds = [0]'))
    printed = study_configs.run_study(
        load_study(str(one), str(tmp_path / 'one')),
        study.parent,
        launcher='submitit-local',
        slurm=dict(gpus=0, cpus=1, time=20, mem=4))
    assert '2 to run, a submitit-local job each' in printed
    assert re.search(r'run 1 of 2: bev seed 0 \(local job \d+', printed)
    assert 'run 2 of 2 done' in printed
    for run in RUNS:
        local = json.loads(
            (work_dir / 'results' / f'{run}_seed0.json').read_text())
        job = json.loads(
            (tmp_path / 'one' / 'results' / f'{run}_seed0.json').read_text())
        assert run_settings(job) == run_settings(local)
        assert job['metrics'] == local['metrics']
        assert job['curve'] == local['curve']
        folder = tmp_path / 'one' / slug(run) / 'seed0'
        assert list((folder / 'submitit').glob('*_result.pkl'))
        assert 'Epoch(test)' in (folder / 'study.log').read_text()


def test_a_killed_run_resumes_and_ends_as_if_never_stopped(
        tiny_study, tmp_path, monkeypatch):
    """A run killed in the middle continues from its last checkpoint, and
    the finished run equals the tiny study's run of the same settings,
    which was never stopped.

    The tiny run (2 epochs of one step, the test split evaluated after
    every step) is deterministic: no colour jitter, no dropout, one
    thread, the sampler's order drawn from (seed, epoch). Its configs' hook
    kills the run's process with SIGKILL (as the end of a job or of the
    machine would, nothing cleaned up) right after the first epoch's
    checkpoint is written, when the environment asks for it; the second
    start of the study resumes that run. Its final weights must equal the
    uninterrupted run's exactly (the same float operations in the same
    order), its metrics and learning curve too (the validation of step 1
    logged before the kill, that of step 2 after it).
    """
    study_file, whole, _ = tiny_study
    folder = study_file.parent
    resume = folder / 'resume.py'
    resume.write_text("_base_ = ['./tiny.py']\nseeds = [0]\n"
                      'runs = [_base_.runs[0]]\nclaims = []\n')
    study = load_study(str(resume), str(tmp_path / 'cut'))
    assert [s['run'] for s in study['specs']] == ['bev']
    cut = tmp_path / 'cut'
    run_dir = cut / 'bev' / 'seed0'

    monkeypatch.setenv('KILL_AFTER_FIRST_CHECKPOINT', '1')
    out = study_configs.run_study(study, folder, may_fail=True)
    assert 'FAILED (bev seed 0, exit -9)' in out, out  # -9: SIGKILL
    assert not (cut / 'results' / 'bev_seed0.json').exists()
    assert (run_dir / 'epoch_1.pth').exists()
    assert not (run_dir / 'epoch_2.pth').exists()
    written = (run_dir / 'epoch_1.pth').stat().st_mtime_ns

    monkeypatch.delenv('KILL_AFTER_FIRST_CHECKPOINT')
    out = study_configs.run_study(study, folder)
    assert '0 already finished' in out and '1 to run' in out
    log = (run_dir / 'study.log').read_text()
    assert 'resumed epoch: 1, iter: 1' in log
    assert (run_dir / 'epoch_1.pth').stat().st_mtime_ns == written

    whole_json, cut_json = (
        json.loads((d / 'results' / 'bev_seed0.json').read_text())
        for d in (whole, cut))
    assert run_settings(cut_json) == run_settings(whole_json)
    assert cut_json['iters'] == whole_json['iters'] == STEPS
    assert cut_json['metrics'] == whole_json['metrics']
    assert [p['iter'] for p in cut_json['curve']] == [1, 2]
    assert cut_json['curve'] == whole_json['curve']
    weights = [
        torch.load(
            d / 'bev' / 'seed0' / f'epoch_{EPOCHS}.pth',
            map_location='cpu')['state_dict'] for d in (whole, cut)
    ]
    assert weights[0].keys() == weights[1].keys()
    for key, value in weights[0].items():
        assert torch.equal(value, weights[1][key]), key
