"""BEVScope: self-supervised surround-view depth with Bird's-Eye-View features.

Importing this package registers every BEVScope module into mmdet3d's
registries; a config loads it with ``custom_imports``.
"""
from . import datasets, evaluation, models

__all__ = ['datasets', 'evaluation', 'models']
