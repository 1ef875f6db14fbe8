from .depth_metric import SurroundDepthMetric
from .functional import compute_depth_errors
from .subset_nuscenes_metric import SampleTokensEval, SubsetNuScenesMetric

__all__ = [
    'SurroundDepthMetric', 'compute_depth_errors', 'SampleTokensEval',
    'SubsetNuScenesMetric'
]
