from .config import ConfigError, load_config, use_gloo_without_cuda

__all__ = ['ConfigError', 'load_config', 'use_gloo_without_cuda']
