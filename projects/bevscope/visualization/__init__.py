"""Pictures and point clouds of surround-view depth (``tools/infer.py``,
:class:`~projects.bevscope.engine.hooks.SurroundDepthVisHook`)."""
from .depth_vis import (BEV_COLOURS, NUSCENES_LAYOUT, add_title, bev_image,
                        brighten, camera_grid, colour_bar, colour_table,
                        colourise, colourise_depth, depth_bar, depth_panel,
                        depth_ticks, depth_to_unit, error_mosaic, legend_band,
                        surround_mosaic, wrap_text)
from .point_cloud import (depth_to_points, read_ply, surround_point_cloud,
                          write_ply)
from .sample_writer import SampleWriter, box_corners, write_rgb
from .video import Video, fit_frame

__all__ = [
    'BEV_COLOURS', 'NUSCENES_LAYOUT', 'add_title', 'bev_image', 'brighten',
    'camera_grid', 'colour_bar', 'colour_table', 'colourise',
    'colourise_depth', 'depth_bar', 'depth_panel', 'depth_ticks',
    'depth_to_unit', 'error_mosaic', 'legend_band', 'surround_mosaic',
    'wrap_text', 'depth_to_points', 'read_ply', 'surround_point_cloud',
    'write_ply', 'SampleWriter', 'box_corners', 'write_rgb', 'Video',
    'fit_frame'
]
