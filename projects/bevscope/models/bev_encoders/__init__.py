from .anchored_deformable_attention import AnchoredDeformableAttention
from .bevformer import BEVFormerEncoder, BEVFormerLayer
from .spatial_cross_attention import SpatialCrossAttention
from .temporal_self_attention import TemporalSelfAttention

__all__ = [
    'AnchoredDeformableAttention', 'BEVFormerEncoder', 'BEVFormerLayer',
    'SpatialCrossAttention', 'TemporalSelfAttention'
]
