"""The atomic file and folder writes every writer of the package uses."""
import os
import stat
import subprocess
import sys

import pytest

from projects.bevscope.utils.fileio import (atomic_open, atomic_path,
                                            remove_stale_temporaries,
                                            replace_dir, staging_dir,
                                            stale_temporaries)


def test_a_file_appears_whole_with_the_umask_permissions(tmp_path):
    path = tmp_path / 'a.png'
    old = os.umask(0o027)
    try:
        with atomic_path(str(path)) as tmp:
            assert tmp.endswith('.png') and not path.exists()
            with open(tmp, 'w') as f:
                f.write('new')
    finally:
        os.umask(old)
    assert path.read_text() == 'new'
    # as open() creates it, not mkstemp's 0o600
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert os.listdir(tmp_path) == ['a.png']


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / 'rows.csv'
    path.write_text('old')
    with pytest.raises(RuntimeError):
        with atomic_open(str(path), 'w') as f:
            f.write('half')
            raise RuntimeError('killed')
    assert path.read_text() == 'old'
    assert os.listdir(tmp_path) == ['rows.csv']


def test_a_folder_replaces_the_old_one_whole(tmp_path):
    final = tmp_path / 'sample'
    final.mkdir()
    (final / 'old.txt').write_text('old')
    tmp = staging_dir(str(final))
    assert os.path.basename(tmp) == f'.sample.tmp-{os.getpid()}'
    with open(os.path.join(tmp, 'new.txt'), 'w') as f:
        f.write('new')
    replace_dir(tmp, str(final))
    assert sorted(os.listdir(tmp_path)) == ['sample']
    assert os.listdir(final) == ['new.txt']
    # into an empty place, too
    replace_dir(staging_dir(str(tmp_path / 'other')), str(tmp_path / 'other'))
    assert sorted(os.listdir(tmp_path)) == ['other', 'sample']


def test_only_the_temporaries_of_gone_processes_are_stale(tmp_path):
    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    alive = subprocess.Popen(['sleep', '60'])
    try:
        for pid in (gone.pid, alive.pid, os.getpid()):
            (tmp_path / f'.data.tmp-{pid}').mkdir()
        (tmp_path / f'.other.tmp-{gone.pid}').mkdir()
        (tmp_path / f'.data.tmp-{gone.pid}0').write_text('a file')
        pattern = r'\.data\.tmp-(?P<pid>\d+)'
        found = stale_temporaries(str(tmp_path), pattern)
        assert [path for path, _ in found
                ] == [str(tmp_path / f'.data.tmp-{gone.pid}')]
        assert found[0][1].group('pid') == str(gone.pid)
        removed = remove_stale_temporaries(str(tmp_path), pattern)
        assert removed == [found[0][0]] and not os.path.exists(removed[0])
        assert len(os.listdir(tmp_path)) == 4
    finally:
        alive.kill()
        alive.wait()
    assert stale_temporaries(str(tmp_path / 'missing'), pattern) == []
