"""``tools/slurm_train.sh`` / ``slurm_test.sh``: the srun command they
start, read by an ``srun`` stand-in on PATH that records its arguments."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FAKE_SRUN = """#!{python}
import json, os, sys
with open(os.environ['SRUN_RECORD'], 'w') as f:
    json.dump(sys.argv[1:], f)
"""


def srun_args(tmp_path, script, args, **env):
    """Run ``bash tools/<script> ARGS``; return what srun was given."""
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir(exist_ok=True)
    srun = bin_dir / 'srun'
    srun.write_text(FAKE_SRUN.format(python=sys.executable))
    srun.chmod(0o755)
    record = tmp_path / 'srun.json'
    full_env = dict(
        os.environ,
        PATH=f'{bin_dir}{os.pathsep}{os.environ["PATH"]}',
        SRUN_RECORD=str(record),
        PYTHON='python3',
        **env)
    for name in ('GPUS', 'GPUS_PER_NODE', 'CPUS_PER_TASK', 'SRUN_ARGS'):
        if name not in env:
            full_env.pop(name, None)
    subprocess.run(['bash', str(ROOT / 'tools' / script), *args],
                   env=full_env,
                   check=True)
    return json.loads(record.read_text())


@pytest.mark.parametrize('script, positional, tool', [
    ('slurm_train.sh', ['CFG.py', 'work_dirs/x'], 'train.py'),
    ('slurm_test.sh', ['CFG.py', 'CKPT.pth'], 'test.py'),
])
def test_srun_command(tmp_path, script, positional, tool):
    got = srun_args(
        tmp_path,
        script, ['gpu', 'bevscope', *positional, '--cfg-options', 'a=1'],
        GPUS='16',
        GPUS_PER_NODE='8',
        CPUS_PER_TASK='6',
        SRUN_ARGS='--qos=high --time=60')
    command = got.index('python3')
    assert got[:command] == [
        '-p', 'gpu', '--job-name=bevscope', '--gres=gpu:8', '--ntasks=16',
        '--ntasks-per-node=8', '--cpus-per-task=6', '--kill-on-bad-exit=1',
        '--qos=high', '--time=60'
    ]
    expected = [str(ROOT / 'tools' / tool), 'CFG.py']
    expected += (['--work-dir=work_dirs/x']
                 if tool == 'train.py' else ['CKPT.pth'])
    expected += ['--launcher', 'slurm', '--cfg-options', 'a=1']
    assert got[command:] == ['python3', '-u', *expected]


def test_defaults_fit_one_node(tmp_path):
    """Without the variables: 8 GPUs on one node, 5 CPUs a task; fewer
    GPUs than 8 ask for that many on the node."""
    got = srun_args(tmp_path, 'slurm_train.sh', ['p', 'j', 'c.py', 'w'])
    assert {
        '--gres=gpu:8', '--ntasks=8', '--ntasks-per-node=8',
        '--cpus-per-task=5'
    } <= set(got)
    got = srun_args(
        tmp_path, 'slurm_train.sh', ['p', 'j', 'c.py', 'w'], GPUS='2')
    assert {'--gres=gpu:2', '--ntasks=2', '--ntasks-per-node=2'} <= set(got)
