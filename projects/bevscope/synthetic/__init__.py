"""A synthetic surround-view world written in the nuScenes v1.0 format.

``generate`` (or ``tools/create_synthetic_nuscenes.py``) writes the nuScenes
tables, images and LiDAR sweeps plus dense true depth and instance masks
beside them; the loaders below read those extras back by the
``sample_data['filename']`` they belong to::

    from projects.bevscope.synthetic import load_dense_depth
    sd = nusc.get('sample_data', cam_token)
    depth = load_dense_depth(nusc.dataroot, sd['filename'])  # (H, W) m
"""
from .api import (dense_depth_path, ground_truth_detections,
                  instance_mask_path, load_dense_depth, load_instance_mask,
                  load_instance_table)
from .sensors import CAMERA_NAMES, CAMERAS, LIDAR
from .writer import DEPTH_SCALE, SyntheticConfig, generate, scene_names

__all__ = [
    'generate', 'SyntheticConfig', 'scene_names', 'load_dense_depth',
    'load_instance_mask', 'load_instance_table', 'dense_depth_path',
    'instance_mask_path', 'ground_truth_detections', 'DEPTH_SCALE',
    'CAMERA_NAMES', 'CAMERAS', 'LIDAR'
]
