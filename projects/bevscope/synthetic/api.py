"""Read the dense depth and instance masks written beside the dataset."""
import json
import os.path as osp
from typing import Dict

import cv2
import numpy as np

from .writer import DEPTH_SCALE, INSTANCE_TABLE, stem_of


def _extra_path(dataroot: str, folder: str, filename: str) -> str:
    channel, stem = stem_of(filename)
    if not channel.startswith('CAM_'):
        raise ValueError(f'{filename} is not a camera sample_data file; '
                         'dense depth and instance masks exist for CAM_* '
                         'images only')
    return osp.join(dataroot, folder, channel, stem + '.png')


def dense_depth_path(dataroot: str, filename: str) -> str:
    """Path of the dense depth PNG of a camera image.

    Args:
        dataroot (str): dataset root (``NuScenes.dataroot``).
        filename (str): the image's ``sample_data['filename']`` (e.g.
            ``samples/CAM_FRONT/<stem>.jpg``) or its full path.

    Returns:
        str: ``<dataroot>/depth_dense/<CAM>/<stem>.png``.
    """
    return _extra_path(dataroot, 'depth_dense', filename)


def instance_mask_path(dataroot: str, filename: str) -> str:
    """Path of the instance-id PNG of a camera image (see above)."""
    return _extra_path(dataroot, 'instance_masks', filename)


def _read_uint16(path: str) -> np.ndarray:
    if not osp.isfile(path):
        raise FileNotFoundError(f'no such file: {path}')
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f'{path} is not a single-channel uint16 PNG')
    return img


def load_dense_depth(dataroot: str, filename: str) -> np.ndarray:
    """True depth of every pixel of a camera image.

    Depth is the camera-frame z (as nuScenes' projected LiDAR depth) at the
    pixel centre, quantised to 1/256 m.

    Args:
        dataroot (str): dataset root.
        filename (str): the image's ``sample_data['filename']``.

    Returns:
        np.ndarray: (H, W) float32 metres, 0 where there is no surface (sky).
    """
    raw = _read_uint16(dense_depth_path(dataroot, filename))
    return raw.astype(np.float32) / np.float32(DEPTH_SCALE)


def load_instance_mask(dataroot: str, filename: str) -> np.ndarray:
    """Per-pixel actor index of a camera image.

    Args:
        dataroot (str): dataset root.
        filename (str): the image's ``sample_data['filename']``.

    Returns:
        np.ndarray: (H, W) int32, 0 for static scenery and sky, else a key
        of :func:`load_instance_table`.
    """
    return _read_uint16(instance_mask_path(dataroot,
                                           filename)).astype(np.int32)


def load_instance_table(dataroot: str) -> Dict[int, dict]:
    """Map instance-mask indices to nuScenes instances.

    Returns:
        dict: index -> ``instance_token``, ``scene_token``, ``category``
        (nuScenes name), ``moving`` (bool), ``speed`` (m/s, constant).
    """
    path = osp.join(dataroot, INSTANCE_TABLE)
    if not osp.isfile(path):
        raise FileNotFoundError(f'no instance table {path}; was {dataroot} '
                                'written by the synthetic generator?')
    with open(path) as f:
        return {int(k): v for k, v in json.load(f).items()}
