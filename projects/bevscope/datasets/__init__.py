from . import transforms
from .surround_depth_dataset import SurroundDepthDataset

__all__ = ['transforms', 'SurroundDepthDataset']
