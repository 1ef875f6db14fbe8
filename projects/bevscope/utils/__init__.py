from .cli import add_runner_args, check_info_files, run_runner, runner_config
from .config import ConfigError, load_config, use_gloo_without_cuda
from .counter import WorkerCounter
from .errors import (BadImageError, ConversionError, DataError, InferError,
                     missing_info_message, one_line)
from .image_check import image_defect
from .weights import download_failure_message, remote_checkpoints

__all__ = [
    'BadImageError', 'ConfigError', 'ConversionError', 'DataError',
    'InferError', 'add_runner_args', 'check_info_files',
    'download_failure_message', 'image_defect', 'load_config',
    'missing_info_message', 'one_line', 'remote_checkpoints', 'run_runner',
    'runner_config', 'use_gloo_without_cuda', 'WorkerCounter'
]
