from .augment import SurroundColorJitter, SurroundResizeCrop
from .bev_augment import SurroundBEVRotate
from .dense_depth import LoadSurroundDenseDepth
from .formatting import PackSurroundInputs
from .loading import LoadSparseDepth, LoadSurroundFrames

__all__ = [
    'LoadSparseDepth', 'LoadSurroundFrames', 'PackSurroundInputs',
    'SurroundColorJitter', 'SurroundResizeCrop', 'LoadSurroundDenseDepth',
    'SurroundBEVRotate'
]
