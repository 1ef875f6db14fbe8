"""BEVScope: self-supervised surround-view depth with Bird's-Eye-View features.

Importing this package registers every BEVScope module into mmdet3d's
registries; a config loads it with ``custom_imports``.
"""
from . import _quiet  # noqa: F401 (first: before mmengine is imported)
from .datasets import SurroundDepthDataset
from .datasets.transforms import (LoadSparseDepth, LoadSurroundDenseDepth,
                                  LoadSurroundFrames, PackSurroundInputs,
                                  SurroundColorJitter, SurroundResizeCrop)
from .engine import (BEVDiagnosticsHook, BEVScopeAmpOptimWrapper,
                     BEVScopeBadImageHook, LossDigitsLogProcessor,
                     PairedInitHook, SplitsValLoop, StepValTrainLoop,
                     SurroundDepthVisHook)
from .evaluation import SurroundDepthMetric
from .models import (BEVScope, ScopeHead, SurroundDepthDataPreprocessor,
                     SurroundPoseNet)
from .models.bev_encoders import (BaseBEVEncoder, BEVDet4DEncoder,
                                  BEVDetEncoder, BEVFormerEncoder,
                                  BEVFormerLayer, SpatialCrossAttention,
                                  TemporalSelfAttention)
from .models.losses import (AdaptivePhotometricLoss, DepthConsistencyLoss,
                            PhotometricLoss, PoseConsistencyLoss,
                            SmoothnessLoss)
from .models.necks import BEVDetFPN

__all__ = [
    # datasets and transforms (DATASETS, TRANSFORMS)
    'SurroundDepthDataset',
    'LoadSurroundFrames',
    'LoadSparseDepth',
    'LoadSurroundDenseDepth',
    'SurroundResizeCrop',
    'SurroundColorJitter',
    'PackSurroundInputs',
    # models (MODELS)
    'BEVScope',
    'ScopeHead',
    'SurroundPoseNet',
    'SurroundDepthDataPreprocessor',
    'BaseBEVEncoder',
    'BEVFormerEncoder',
    'BEVFormerLayer',
    'BEVDetEncoder',
    'BEVDet4DEncoder',
    'BEVDetFPN',
    'SpatialCrossAttention',
    'TemporalSelfAttention',
    'PhotometricLoss',
    'AdaptivePhotometricLoss',
    'SmoothnessLoss',
    'PoseConsistencyLoss',
    'DepthConsistencyLoss',
    # metrics (METRICS)
    'SurroundDepthMetric',
    # hooks (HOOKS)
    'SurroundDepthVisHook',
    'BEVScopeBadImageHook',
    'BEVDiagnosticsHook',
    'PairedInitHook',
    # optimizer wrappers (OPTIM_WRAPPERS)
    'BEVScopeAmpOptimWrapper',
    # log processors (LOG_PROCESSORS)
    'LossDigitsLogProcessor',
    # loops (LOOPS)
    'SplitsValLoop',
    'StepValTrainLoop'
]
