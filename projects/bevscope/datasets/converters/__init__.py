"""Dataset converters: raw dataset tables -> BEVScope info files."""
from .nuscenes_converter import (ADJACENT_KEYS, CAM_NAMES, HISTORY_KEYS,
                                 INFO_FORMAT, INFO_VERSION,
                                 create_surround_infos, info_filename)

__all__ = [
    'ADJACENT_KEYS', 'CAM_NAMES', 'HISTORY_KEYS', 'INFO_FORMAT',
    'INFO_VERSION', 'create_surround_infos', 'info_filename'
]
