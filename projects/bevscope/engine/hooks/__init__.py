from .bad_image_hook import BEVScopeBadImageHook
from .bev_diagnostics_hook import (BEVDiagnosticsHook, GradientProbe,
                                   bev_attention_shares, grad_rms)
from .depth_vis_hook import SurroundDepthVisHook
from .paired_init_hook import PairedInitHook, init_by_name, name_seed

__all__ = [
    'BEVScopeBadImageHook', 'BEVDiagnosticsHook', 'GradientProbe',
    'SurroundDepthVisHook', 'bev_attention_shares', 'grad_rms',
    'PairedInitHook', 'init_by_name', 'name_seed'
]
