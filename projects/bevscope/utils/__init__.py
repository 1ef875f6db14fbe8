from .cli import add_runner_args, runner_config
from .config import ConfigError, load_config, use_gloo_without_cuda

__all__ = [
    'ConfigError', 'add_runner_args', 'load_config', 'runner_config',
    'use_gloo_without_cuda'
]
