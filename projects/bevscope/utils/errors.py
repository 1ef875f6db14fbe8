"""Errors about bad input data, each said in one line.

The command-line tools print a :class:`DataError` alone (``error: ...``,
exit status 1) instead of a traceback: the message names the file, sample
token or key at fault, which is all the user needs to act on. A bug of the
code is not a ``DataError`` and keeps its traceback.
"""
from typing import Optional

from mmengine.fileio import exists


class DataError(Exception):
    """Input data that cannot be used; the message names the file or token.
    """


class BadImageError(DataError):
    """An image file that is empty, truncated or cannot be decoded.

    Args:
        message (str): Names the file and the sample.
        path (str, optional): The file. Defaults to None.
    """

    def __init__(self, message: str, path: Optional[str] = None) -> None:
        super().__init__(message)
        self.path = path


class ConversionError(DataError):
    """A dataset that ``tools/create_data.py`` cannot convert."""


class InferError(DataError):
    """Input that inference (``tools/infer.py``,
    :class:`~projects.bevscope.apis.SurroundDepthInferencer`) cannot use:
    a checkpoint, a sample selection, a camera folder."""


def one_line(err: DataError) -> str:
    """The message of a data error as one line.

    An error raised in a DataLoader worker reaches the main process as
    ``type(err)("Caught ... Original Traceback ...")``; its last line holds
    the original message.

    Args:
        err (DataError): The error.

    Returns:
        str: The original message, without traceback.
    """
    text = str(err)
    if 'Original Traceback' in text:
        last = [line for line in text.splitlines() if line.strip()][-1]
        name = type(err).__name__
        head, sep, tail = last.partition(f'{name}: ')
        text = tail if sep else last
    return ' '.join(text.split())


def missing_info_message(path: str,
                         data_root: Optional[str],
                         where: str,
                         backend_args: Optional[dict] = None) -> str:
    """What to say when an info file is not there.

    A data root that does not exist (a typo, or nuScenes not downloaded
    yet) is named as such: ``tools/create_data.py`` cannot create the
    info files in it. Otherwise the message gives the command that
    creates them.

    Args:
        path (str): The info file looked for.
        data_root (str, optional): The dataset's ``data_root``.
        where (str): Who asked (``train_dataloader``, a split, ...).
        backend_args (dict, optional): mmengine file backend arguments.
            Defaults to None.

    Returns:
        str: One line.
    """
    if data_root and not exists(data_root, backend_args=backend_args):
        return (f'data root {data_root} ({where}) not found; check the '
                f'path: data_root is the nuScenes folder (with samples/ and '
                f'v1.0-*/), in which python tools/create_data.py nuscenes '
                f'--root-path <that folder> writes the info files')
    return (f'info file {path} ({where}) not found; create it with python '
            f'tools/create_data.py nuscenes --root-path '
            f'{data_root or "<data root>"}')


__all__ = [
    'BadImageError', 'ConversionError', 'DataError', 'missing_info_message',
    'one_line'
]
