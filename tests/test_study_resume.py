"""``tools/study.py`` continues a run killed in the middle from its last
checkpoint, and the finished run equals one that was never stopped.

The tiny run (2 epochs of 2 steps, the test split evaluated after every
step) is deterministic: no colour jitter, no dropout, one thread, the
sampler's order drawn from (seed, epoch). A hook in its config kills the
run's process with SIGKILL (as the end of a job or of the machine would,
nothing cleaned up) right after the first epoch's checkpoint is written,
when the environment asks for it; the second start of the study resumes
that run. Its final weights must equal the uninterrupted run's exactly (the
same float operations in the same order), its metrics and learning curve
too (the validations of step 1-2 logged before the kill, those of steps
3-4 after it).
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import torch

import study_configs

ROOT = Path(__file__).resolve().parents[1]

KILL_HOOK = '''
import os
import signal

from mmengine.hooks import Hook
from mmengine.registry import HOOKS


@HOOKS.register_module()
class KillAfterFirstCheckpoint(Hook):
    """SIGKILL this process after the first epoch's checkpoint, when
    KILL_AFTER_FIRST_CHECKPOINT is set."""
    priority = 'LOWEST'  # after CheckpointHook

    def after_train_epoch(self, runner):
        if os.environ.get('KILL_AFTER_FIRST_CHECKPOINT') and runner.epoch == 0:
            os.kill(os.getpid(), signal.SIGKILL)
'''
EXTRA = """
custom_imports = dict(
    imports=['projects.bevscope', 'kill_hook'], allow_failed_imports=False)
custom_hooks = _base_.custom_hooks + [dict(type='KillAfterFirstCheckpoint')]
"""
STUDY = """
title = 'Resume'
seeds = [0]
eval_every = 1
cfg_options = {{'train_cfg.max_epochs': 2}}
runs = [dict(name='bev', config={bev!r})]
"""


def study(folder, work_dir, kill):
    """Run the study in a process of its own; return (exit code, output)."""
    env = dict(
        os.environ,
        OMP_NUM_THREADS='1',
        PYTHONPATH=os.pathsep.join(
            [str(folder), os.environ.get('PYTHONPATH',
                                         '')]).rstrip(os.pathsep))
    env.pop('KILL_AFTER_FIRST_CHECKPOINT', None)
    if kill:
        env['KILL_AFTER_FIRST_CHECKPOINT'] = '1'
    proc = subprocess.run([
        sys.executable,
        str(ROOT / 'tools' / 'study.py'),
        str(folder / 'resume.py'), '--work-dir',
        str(work_dir), '--no-reuse'
    ],
                          cwd=ROOT,
                          env=env,
                          capture_output=True,
                          text=True)
    return proc.returncode, proc.stdout + proc.stderr


def test_a_killed_run_resumes_and_ends_as_if_never_stopped(
        synthetic_infos, tmp_path):
    (tmp_path / 'kill_hook.py').write_text(KILL_HOOK)
    bev, _ = study_configs.write_configs(tmp_path, synthetic_infos, EXTRA)
    (tmp_path / 'resume.py').write_text(STUDY.format(bev=str(bev)))

    rc, out = study(tmp_path, tmp_path / 'whole', kill=False)
    assert rc == 0, out
    rc, out = study(tmp_path, tmp_path / 'cut', kill=True)
    run_dir = tmp_path / 'cut' / 'bev' / 'seed0'
    assert rc != 0 and 'FAILED' in out, out
    assert not (tmp_path / 'cut' / 'results' / 'bev_seed0.json').exists()
    assert (run_dir / 'epoch_1.pth').exists()
    assert not (run_dir / 'epoch_2.pth').exists()
    written = (run_dir / 'epoch_1.pth').stat().st_mtime_ns

    rc, out = study(tmp_path, tmp_path / 'cut', kill=False)
    assert rc == 0, out
    assert '0 already finished' in out and '1 to run' in out
    log = (run_dir / 'study.log').read_text()
    assert 'resumed epoch: 1, iter: 2' in log
    assert (run_dir / 'epoch_1.pth').stat().st_mtime_ns == written

    whole, cut = (
        json.loads((tmp_path / d / 'results' / 'bev_seed0.json').read_text())
        for d in ('whole', 'cut'))
    assert cut['iters'] == whole['iters'] == 4
    assert cut['metrics'] == whole['metrics']
    assert [p['iter'] for p in cut['curve']] == [1, 2, 3, 4]
    assert cut['curve'] == whole['curve']
    weights = [
        torch.load(
            tmp_path / d / 'bev' / 'seed0' / 'epoch_2.pth',
            map_location='cpu')['state_dict'] for d in ('whole', 'cut')
    ]
    assert weights[0].keys() == weights[1].keys()
    for key, value in weights[0].items():
        assert torch.equal(value, weights[1][key]), key
