"""Writing files and folders so that a reader never sees half of one.

mmengine.fileio writes in place (``LocalBackend.put`` opens the final
path), so a run killed mid-write leaves a truncated file under the final
name. Here a file is written to a hidden temporary sibling and renamed onto
its name (a rename within one folder is atomic on POSIX), and a folder is
staged as ``.<name>.tmp-<pid>`` beside its final place. Temporaries carry
the writing process's id, so that a later run can tell those of killed
runs (:func:`stale_temporaries`) from those of runs still going.

The converters, the synthetic writer, the point cloud and sample writers,
the video writer and the metric's per-image file all write through these.
"""
import os
import os.path as osp
import re
import shutil
import tempfile
from contextlib import contextmanager
from typing import IO, Iterator, List, Optional, Tuple


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str, suffix: Optional[str] = None) -> Iterator[str]:
    """A temporary path to write ``path`` to; renamed onto it on success.

    The temporary file is a hidden sibling ``.<name>.<random>.tmp<ext>``
    (``<ext>`` is ``path``'s extension, so that writers that choose the
    format by the extension, OpenCV's, pick the right one). It gets the
    permissions of a file that ``open`` creates (``0o666`` less the umask),
    not ``mkstemp``'s ``0o600``. On an exception it is removed and the
    exception goes on; ``path`` is untouched.

    Args:
        path (str): The final file; its folder must exist.
        suffix (str, optional): End of the temporary name instead of
            ``.tmp<ext>``. Defaults to None.

    Yields:
        str: The temporary path (an empty file already there).
    """
    folder, name = osp.split(osp.abspath(path))
    if suffix is None:
        suffix = '.tmp' + osp.splitext(name)[1]
    fd, tmp = tempfile.mkstemp(prefix=f'.{name}.', suffix=suffix, dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if osp.lexists(tmp):
            os.remove(tmp)
        raise


@contextmanager
def atomic_open(path: str, mode: str = 'wb', **kwargs) -> Iterator[IO]:
    """``open(path, mode, **kwargs)`` through :func:`atomic_path`.

    Args:
        path (str): The final file.
        mode (str): A writing mode. Defaults to 'wb'.
        **kwargs: More arguments of ``open`` (``newline=''`` for csv).

    Yields:
        file: The open temporary file; closed and renamed after the block.
    """
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as f:
            yield f


def staging_dir(final: str) -> str:
    """Create the empty temporary folder ``.<name>.tmp-<pid>`` beside
    ``final`` (one of an earlier run of this process id removed first).

    Args:
        final (str): Where the finished folder goes (:func:`replace_dir`).

    Returns:
        str: The temporary folder.
    """
    final = osp.abspath(final)
    tmp = osp.join(
        osp.dirname(final), f'.{osp.basename(final)}.tmp-{os.getpid()}')
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    return tmp


def replace_dir(staging: str, final: str) -> None:
    """Move a finished folder into place, replacing an older one.

    An existing ``final`` is renamed aside to ``.<name>.old-<pid>`` first
    and removed once the new one is in place, so ``final`` is always the
    old or the new folder whole; a run killed between the two renames
    leaves the old one under that name (the synthetic writer restores it).

    Args:
        staging (str): The finished folder, on ``final``'s file system.
        final (str): Its place.
    """
    final = osp.abspath(final)
    if not osp.exists(final):
        os.rename(staging, final)
        return
    old = osp.join(
        osp.dirname(final), f'.{osp.basename(final)}.old-{os.getpid()}')
    shutil.rmtree(old, ignore_errors=True)
    os.rename(final, old)
    os.rename(staging, final)
    shutil.rmtree(old, ignore_errors=True)


def process_alive(pid: int) -> bool:
    """Whether a process with that id exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def stale_temporaries(folder: str, pattern: str) -> List[Tuple[str, re.Match]]:
    """Temporary folders in ``folder`` left by runs that were killed.

    A stale one is a folder (not a link) whose name matches ``pattern``,
    which this user owns and whose process, the pattern's group ``pid``,
    is neither this one nor alive.

    Args:
        folder (str): Where to look (missing: nothing found).
        pattern (str): A regular expression of the whole name with a group
            ``pid``; name the host in it where folders are shared between
            machines.

    Returns:
        list[tuple[str, re.Match]]: Each stale folder's path and match, by
        name.
    """
    if not osp.isdir(folder):
        return []
    regex = re.compile(pattern)
    found = []
    for name in sorted(os.listdir(folder)):
        match = regex.fullmatch(name)
        path = osp.join(folder, name)
        if match is None or not osp.isdir(path) or osp.islink(path):
            continue
        pid = int(match.group('pid'))
        if (pid == os.getpid() or process_alive(pid)
                or os.stat(path).st_uid != os.getuid()):
            continue
        found.append((path, match))
    return found


def remove_stale_temporaries(folder: str, pattern: str) -> List[str]:
    """Remove the :func:`stale_temporaries` of ``folder``.

    Args:
        folder (str): Where to look.
        pattern (str): As :func:`stale_temporaries`.

    Returns:
        list[str]: The removed folders.
    """
    removed = []
    for path, _ in stale_temporaries(folder, pattern):
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed
