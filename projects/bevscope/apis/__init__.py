"""Depth from Python: ``SurroundDepthInferencer(config, checkpoint)``."""
from .inputs import checkpoint_name, folder_inputs, sample_folder, split_inputs
from .surround_depth_inferencer import SurroundDepthInferencer, init_scope

__all__ = [
    'SurroundDepthInferencer', 'checkpoint_name', 'folder_inputs',
    'init_scope', 'sample_folder', 'split_inputs'
]
