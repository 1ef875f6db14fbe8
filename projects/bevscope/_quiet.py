"""Warnings of the pinned stack that say nothing about BEVScope.

mmengine 0.10.7 imports ``pkg_resources``, which the pinned setuptools
warns about at every import (and at every config load with
``custom_imports``). Imported first by ``projects.bevscope``.
"""
import warnings

warnings.filterwarnings(
    'ignore', message='pkg_resources is deprecated', category=UserWarning)
