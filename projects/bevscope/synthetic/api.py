"""Read the extras written beside the dataset; a perfect detector."""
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


def ground_truth_detections(nusc,
                            split: str,
                            min_lidar_pts: int = 1) -> Dict[str, dict]:
    """The annotations of a split as a nuScenes detection submission.

    A perfect detector, to check an evaluation pipeline end to end: the
    devkit's detection evaluation of it gives mAP and NDS of 1 when every
    class is present. Velocities are the devkit's ``box_velocity`` (0 for
    an object annotated once), attributes the annotated ones.

    Args:
        nusc (NuScenes): the dataset tables.
        split (str): a ``nuscenes.utils.splits`` split, e.g. 'mini_val'.
        min_lidar_pts (int): leave out boxes with fewer LiDAR points (the
            devkit drops such ground truth). Defaults to 1.

    Returns:
        dict: ``meta`` and ``results`` (sample token -> list of boxes), the
        submission format of ``nuscenes.eval.detection``.
    """
    from nuscenes.eval.detection.utils import category_to_detection_name
    from nuscenes.utils.splits import create_splits_scenes
    scenes = set(create_splits_scenes()[split])
    results = {}
    for sample in nusc.sample:
        if nusc.get('scene', sample['scene_token'])['name'] not in scenes:
            continue
        boxes = []
        for token in sample['anns']:
            ann = nusc.get('sample_annotation', token)
            name = category_to_detection_name(ann['category_name'])
            if name is None or ann['num_lidar_pts'] < min_lidar_pts:
                continue
            velocity = nusc.box_velocity(token)[:2]
            attrs = ann['attribute_tokens']
            boxes.append(
                dict(
                    sample_token=sample['token'],
                    translation=list(ann['translation']),
                    size=list(ann['size']),
                    rotation=list(ann['rotation']),
                    velocity=[float(v) if v == v else 0.0 for v in velocity],
                    detection_name=name,
                    detection_score=1.0,
                    attribute_name=nusc.get('attribute', attrs[0])['name']
                    if attrs else ''))
        results[sample['token']] = boxes
    meta = dict(
        use_camera=True,
        use_lidar=False,
        use_radar=False,
        use_map=False,
        use_external=False)
    return dict(meta=meta, results=results)
