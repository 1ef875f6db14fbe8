from .depth_consistency import DepthConsistencyLoss
from .photometric import SSIM, AdaptivePhotometricLoss, PhotometricLoss
from .pose_consistency import PoseConsistencyLoss
from .smoothness import SmoothnessLoss

__all__ = [
    'SSIM', 'AdaptivePhotometricLoss', 'DepthConsistencyLoss',
    'PhotometricLoss', 'PoseConsistencyLoss', 'SmoothnessLoss'
]
