"""Config loading for the command-line tools, with errors a user can act on.

mmengine's ``Config.fromfile`` raises deep inside its parser for a missing
file, and ``merge_from_dict`` silently *adds* a mistyped ``--cfg-options`` key.
The tools call :func:`load_config` instead, which raises :class:`ConfigError`
with one line naming the file or the key at fault.
"""
import difflib
import os.path as osp
from typing import Any, Dict, Optional

from mmengine.config import Config


class ConfigError(ValueError):
    """A config file or override that cannot be used, said in one line."""


def _check_override(cfg: Config, key: str) -> None:
    """Raise if ``key`` (``a.b.0.c``) does not name an existing entry."""
    node: Any = cfg._cfg_dict
    walked = []
    for part in key.split('.'):
        if isinstance(node, (list, tuple)) and part.isdigit():
            if int(part) >= len(node):
                raise ConfigError(
                    f'--cfg-options key "{key}": "{".".join(walked)}" has '
                    f'{len(node)} items, no index {part}')
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node:
                close = difflib.get_close_matches(part, list(node), n=3)
                where = '.'.join(walked) or 'the config'
                hint = f'; did you mean {", ".join(close)}?' if close else ''
                raise ConfigError(f'--cfg-options key "{key}": {where} has '
                                  f'no key "{part}"{hint}')
            node = node[part]
        else:
            raise ConfigError(
                f'--cfg-options key "{key}": "{".".join(walked)}" is a '
                f'value of type {type(node).__name__}, not a dict or list')
        walked.append(part)


def load_config(path: str,
                cfg_options: Optional[Dict[str, Any]] = None) -> Config:
    """Load a config file and apply command-line overrides strictly.

    Args:
        path (str): Path of the config file.
        cfg_options (dict, optional): ``key=value`` overrides in mmengine's
            dotted form; every key must already exist in the config (a
            typo is an error, not a new key). Defaults to None.

    Returns:
        Config: The merged config.

    Raises:
        ConfigError: The file is missing or unparsable, or an override key
            names nothing in the config.
    """
    if not osp.isfile(path):
        raise ConfigError(f'config file not found: {path}')
    try:
        cfg = Config.fromfile(path)
    except Exception as err:  # the parser's own message names the line
        raise ConfigError(f'cannot parse config {path}: '
                          f'{type(err).__name__}: {err}') from err
    if cfg_options:
        for key in cfg_options:
            _check_override(cfg, key)
        cfg.merge_from_dict(cfg_options)
    return cfg


def use_gloo_without_cuda(cfg: Config) -> None:
    """Make a distributed config run on a CPU-only host.

    The configs name NCCL (the right backend for GPUs). Without CUDA,
    torchrun needs gloo; mmengine 0.10's pytorch launcher calls
    ``torch.cuda.set_device`` unconditionally, so the gloo process group is
    started here (the Runner then finds it initialised and skips its own);
    and DistributedDataParallel must get ``device_ids=None`` (mmengine passes
    ``[LOCAL_RANK]``, valid only for GPU modules). So
    ``tools/dist_train.sh CONFIG 2`` runs on a laptop.
    """
    import torch
    import torch.distributed as torch_dist
    if cfg.get('launcher', 'none') == 'none' or torch.cuda.is_available():
        return
    if cfg.launcher != 'pytorch':
        raise ConfigError(f'launcher "{cfg.launcher}" needs CUDA; on a CPU '
                          'host use tools/dist_train.sh (torchrun)')
    cfg.setdefault('env_cfg', {}).setdefault('dist_cfg', {})
    cfg.env_cfg.dist_cfg.backend = 'gloo'
    if not torch_dist.is_initialized():
        torch_dist.init_process_group(backend='gloo', init_method='env://')
    wrapper = cfg.get('model_wrapper_cfg') or dict(
        type='MMDistributedDataParallel',
        broadcast_buffers=False,
        find_unused_parameters=cfg.get('find_unused_parameters', False))
    wrapper['device_ids'] = None  # explicit keys win over mmengine's default
    cfg.model_wrapper_cfg = wrapper


__all__ = ['ConfigError', 'load_config', 'use_gloo_without_cuda']
