"""``tools/study.py`` as a user runs it, on the shared tiny study (trained
through the package by the ``tiny_study`` fixture, each run a process of
its own through ``python -m projects.bevscope.studies --run-one``):
``--report-only`` in a process of its own prints the table it writes and
where it is; a changed override is refused in one line; failed runs end
it with an error naming them, after the table of the others. The study
engine itself is tested in ``tests/studies/``."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from projects.bevscope.studies import build_report, load_study
import tiny

ROOT = Path(__file__).resolve().parents[1]


def test_the_command_line(tiny_study, monkeypatch):
    study, work_dir, _ = tiny_study
    # the table of the finished runs as they are now, from the package
    table = build_report(load_study(str(study), str(work_dir)))
    (work_dir / 'tiny.md').unlink()
    result = subprocess.run([
        sys.executable,
        str(ROOT / 'tools' / 'study.py'),
        str(study), '--work-dir',
        str(work_dir), '--report-only'
    ],
                            cwd=ROOT,
                            env=dict(os.environ, OMP_NUM_THREADS='1'),
                            capture_output=True,
                            text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    assert (work_dir / 'tiny.md').read_text() == table
    # the table is printed, then where it is
    assert result.stdout == f'{table}\n[study] table: {work_dir / "tiny.md"}\n'

    with pytest.raises(SystemExit) as exit_:
        tiny.load_tool('study').main([
            str(study), '--work-dir',
            str(work_dir), '--report-only', '--cfg-options',
            'train_cfg.max_epochs=3'
        ])
    message = str(exit_.value.code)
    assert message.startswith('error: ') and '\n' not in message
    assert 'train_cfg.max_epochs: 2 -> 3' in message
    assert 'bev_seed0.json' in message

    # a failed run: the table of the others is still written, then the
    # tool ends with an error naming the failed runs
    tool = tiny.load_tool('study')
    monkeypatch.setattr(tool, 'run_study', lambda *args, **kw: ['bev seed 1'])
    (work_dir / 'tiny.md').unlink()
    with pytest.raises(SystemExit) as exit_:
        tool.main([str(study), '--work-dir', str(work_dir)])
    assert str(exit_.value.code) == (
        'error: 1 run(s) failed: bev seed 1 (logs: study.log in each work '
        'dir)')
    assert (work_dir / 'tiny.md').read_text() == table
