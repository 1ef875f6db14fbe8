from .depth_metric import SurroundDepthMetric
from .functional import compute_depth_errors

__all__ = ['SurroundDepthMetric', 'compute_depth_errors']
