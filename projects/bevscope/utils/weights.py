"""Pretrained weights that a config downloads, and what to say when it can't.

The paper config starts its image backbone and pose encoder from ImageNet
(``torchvision://resnet34`` / ``resnet18``). mmengine downloads them into
torch hub's cache on first use; without network that ends in a raw
``urllib`` traceback. :func:`download_failure_message` says instead which
weights are missing, where to put them and how to start from random
weights.
"""
import os.path as osp
from typing import Any, List, Tuple
from urllib.parse import urlparse

from mmengine.config import Config

REMOTE_PREFIXES = ('torchvision://', 'modelzoo://', 'http://', 'https://')


def _remote(value: Any) -> bool:
    return isinstance(value, str) and value.startswith(REMOTE_PREFIXES)


def remote_checkpoints(cfg: Config) -> List[Tuple[str, str]]:
    """The downloaded checkpoints of ``cfg.model`` and the keys that set them.

    Two forms are found: an ``init_cfg`` holding ``dict(type='Pretrained',
    checkpoint=URL)`` (alone or in a list) and a ``pretrained=URL``
    argument.

    Args:
        cfg (Config): A loaded config.

    Returns:
        list[tuple[str, str]]: ``(key, checkpoint)``, where setting the
        dotted ``key`` (``model.backbone.init_cfg``) to None starts that part
        from random weights.
    """
    found = []

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                here = f'{path}.{key}'
                if key == 'pretrained' and _remote(value):
                    found.append((here, value))
                elif key == 'init_cfg':
                    inits = value if isinstance(value, list) else [value]
                    for init in inits:
                        if (isinstance(init, dict)
                                and init.get('type') == 'Pretrained'
                                and _remote(init.get('checkpoint'))):
                            found.append((here, init['checkpoint']))
                else:
                    walk(value, here)
        elif isinstance(node, (list, tuple)):
            for idx, value in enumerate(node):
                walk(value, f'{path}.{idx}')

    walk(cfg.get('model', {}), 'model')
    return found


def checkpoint_url(checkpoint: str) -> str:
    """The URL that mmengine downloads for a checkpoint name.

    Args:
        checkpoint (str): ``torchvision://NAME``, ``modelzoo://NAME`` or an
            ``http(s)://`` URL.

    Returns:
        str: The URL (unchanged for http(s)).
    """
    for prefix in ('torchvision://', 'modelzoo://'):
        if checkpoint.startswith(prefix):
            from mmengine.runner.checkpoint import get_torchvision_models
            return get_torchvision_models()[checkpoint[len(prefix):]]
    return checkpoint


def hub_checkpoint_dir() -> str:
    """torch hub's checkpoint cache (``$TORCH_HOME/hub/checkpoints``)."""
    import torch
    return osp.join(torch.hub.get_dir(), 'checkpoints')


def missing_checkpoints(cfg: Config) -> List[Tuple[str, str, str]]:
    """The remote checkpoints of ``cfg`` that are not in the hub cache.

    Args:
        cfg (Config): A loaded config.

    Returns:
        list[tuple[str, str, str]]: ``(key, checkpoint, file name)``.
    """
    missing = []
    for key, ckpt in remote_checkpoints(cfg):
        name = osp.basename(urlparse(checkpoint_url(ckpt)).path)
        if not osp.isfile(osp.join(hub_checkpoint_dir(), name)):
            missing.append((key, ckpt, name))
    return missing


def download_failure_message(cfg: Config, err: BaseException) -> str:
    """One line for a failed download of the config's pretrained weights.

    Args:
        cfg (Config): The config being run.
        err (BaseException): The network error.

    Returns:
        str: Which weights could not be fetched (checkpoint and file name),
        the directory to put the files in, and the ``--cfg-options`` that
        start those parts from random weights instead; empty when every
        remote checkpoint of ``cfg`` is cached already (the error is then
        about something else).
    """
    missing = missing_checkpoints(cfg)
    if not missing:
        return ''
    names = ', '.join(f'{ckpt} ({name})' for _, ckpt, name in missing)
    reason = getattr(err, 'reason', None) or err
    keys = ' '.join(f'{key}=None' for key, _, _ in missing)
    return (f'cannot download the pretrained weights {names}: {reason}; put '
            f'the file(s) into {hub_checkpoint_dir()}/ or start from random '
            f'weights with --cfg-options {keys}')


__all__ = [
    'checkpoint_url', 'download_failure_message', 'hub_checkpoint_dir',
    'missing_checkpoints', 'remote_checkpoints'
]
