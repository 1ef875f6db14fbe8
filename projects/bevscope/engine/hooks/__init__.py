from .bad_image_hook import BEVScopeBadImageHook
from .depth_vis_hook import SurroundDepthVisHook

__all__ = ['BEVScopeBadImageHook', 'SurroundDepthVisHook']
