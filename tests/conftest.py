"""Shared pytest fixtures.

The repository root goes on ``sys.path`` so that ``projects.bevscope`` imports
as it does for ``tools/*.py`` and for configs' ``custom_imports``.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
