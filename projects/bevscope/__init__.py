"""BEVScope: self-supervised surround-view depth with Bird's-Eye-View features.

Importing this package registers every BEVScope module into mmdet3d's
registries; a config loads it with ``custom_imports``.
"""
from .datasets import SurroundDepthDataset
from .datasets.transforms import (LoadSparseDepth, LoadSurroundFrames,
                                  PackSurroundInputs, SurroundColorJitter,
                                  SurroundResizeCrop)
from .evaluation import SurroundDepthMetric
from .models import (BEVScope, ScopeHead, SurroundDepthDataPreprocessor,
                     SurroundPoseNet)
from .models.bev_encoders import (BEVFormerEncoder, BEVFormerLayer,
                                  SpatialCrossAttention, TemporalSelfAttention)
from .models.losses import (AdaptivePhotometricLoss, DepthConsistencyLoss,
                            PhotometricLoss, PoseConsistencyLoss,
                            SmoothnessLoss)

__all__ = [
    # datasets and transforms (DATASETS, TRANSFORMS)
    'SurroundDepthDataset',
    'LoadSurroundFrames',
    'LoadSparseDepth',
    'SurroundResizeCrop',
    'SurroundColorJitter',
    'PackSurroundInputs',
    # models (MODELS)
    'BEVScope',
    'ScopeHead',
    'SurroundPoseNet',
    'SurroundDepthDataPreprocessor',
    'BEVFormerEncoder',
    'BEVFormerLayer',
    'SpatialCrossAttention',
    'TemporalSelfAttention',
    'PhotometricLoss',
    'AdaptivePhotometricLoss',
    'SmoothnessLoss',
    'PoseConsistencyLoss',
    'DepthConsistencyLoss',
    # metrics (METRICS)
    'SurroundDepthMetric'
]
