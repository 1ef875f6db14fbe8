"""Dataset converters: raw dataset tables (or one's own camera folders)
-> BEVScope info files (info dicts)."""
from .image_folder import IMAGE_EXTS, image_folder_infos
from .nuscenes_converter import (ADJACENT_KEYS, CAM_NAMES, HISTORY_KEYS,
                                 INFO_FORMAT, INFO_VERSION,
                                 create_surround_infos, info_filename)

__all__ = [
    'IMAGE_EXTS', 'image_folder_infos', 'ADJACENT_KEYS', 'CAM_NAMES',
    'HISTORY_KEYS', 'INFO_FORMAT', 'INFO_VERSION', 'create_surround_infos',
    'info_filename'
]
