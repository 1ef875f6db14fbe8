"""One's own camera folders and ``calibration.json`` -> info dicts.

The inputs of :class:`~projects.bevscope.apis.SurroundDepthInferencer`
(``tools/infer.py --images``) where there is no nuScenes table: a folder of
one sub-folder per camera, frame k the k-th image (by name) of each, and a
calibration file of one nuScenes ``calibrated_sensor`` record per camera.
"""
import os
import os.path as osp
from typing import List, Optional, Sequence, Union

import mmcv
import numpy as np
from mmengine.fileio import get, load

from ...utils import InferError
from .nuscenes_converter import ADJACENT_KEYS, pad_intrinsics, pose_matrix

#: The image files of a camera folder.
IMAGE_EXTS = ('.jpg', '.jpeg', '.png')


def folder_calibration(path: str, cam_names: Sequence[str]) -> dict:
    """Each camera's ``cam2img`` and ``cam2ego`` from a calibration file.

    Args:
        path (str): JSON of camera name -> nuScenes calibrated_sensor
            record (``translation``, ``rotation`` as w x y z,
            ``camera_intrinsic``).
        cam_names (Sequence[str]): The cameras it must hold.

    Returns:
        dict: Camera -> ``cam2img`` (4 x 4), ``cam2ego`` (4 x 4) and
        ``ego2global`` (the identity), as lists.

    Raises:
        InferError: A missing or unreadable file, or a camera without a
            complete record.
    """
    if not osp.isfile(path):
        raise InferError(f'calibration file not found: {path}')
    try:
        calib = load(path)
    except Exception as err:
        raise InferError(f'cannot read calibration {path}: {err}') from err
    calibs = {}
    need = ('translation', 'rotation', 'camera_intrinsic')
    for cam in cam_names:
        record = calib.get(cam) if isinstance(calib, dict) else None
        if not isinstance(record, dict) or not all(k in record for k in need):
            raise InferError(f'calibration {path} has no complete '
                             f'entry for camera {cam} (needs {need})')
        calibs[cam] = dict(
            cam2img=pad_intrinsics(record['camera_intrinsic']).tolist(),
            cam2ego=pose_matrix(record).tolist(),
            ego2global=np.eye(4).tolist())
    return calibs


def image_folder_infos(folder: str,
                       cam_names: Sequence[str],
                       frame_ids: Sequence[Union[int, str]] = (0, ),
                       calib: Optional[str] = None) -> List[dict]:
    """Info dicts, one per frame, of one's own camera folders.

    ``folder`` holds one folder per camera of ``cam_names``; frame k is
    the k-th image (by name) of every folder, token ``frame_<k:06d>``.
    Without ego poses, every frame's ``ego2global`` is the identity, the
    point cloud is in the frame of the calibration's ``translation`` /
    ``rotation`` (the ego frame in nuScenes), and an adjacent frame the
    config asks for (t-1, or the history frame of the temporal BEV) is the
    frame itself, as at the start of a nuScenes scene.

    Args:
        folder (str): The camera folders' parent.
        cam_names (Sequence[str]): The cameras, in the model's order.
        frame_ids (Sequence[int | str]): The frames of each sample, the
            target (0) first, as the dataset's ``frame_ids`` (and its named
            ``history_frame``). Defaults to (0, ).
        calib (str, optional): The calibration file (see
            :func:`folder_calibration`). Defaults to
            ``<folder>/calibration.json``.

    Returns:
        list[dict]: The info dicts, in the layout of the converter's.

    Raises:
        InferError: A missing camera folder or calibration entry, folders
            with different image counts, an empty folder, an image that
            cannot be decoded.
    """
    cam_names, frame_ids = list(cam_names), list(frame_ids)
    if not osp.isdir(folder):
        raise InferError(f'images folder not found: {folder}')
    missing = [c for c in cam_names if not osp.isdir(osp.join(folder, c))]
    if missing:
        raise InferError(f'images folder {folder} has no folder for camera '
                         f'{", ".join(missing)} (it needs one per camera of '
                         f'the config: {", ".join(cam_names)})')
    calibs = folder_calibration(
        calib or osp.join(folder, 'calibration.json'), cam_names)
    frames = {}
    for cam in cam_names:
        names = sorted(
            f for f in os.listdir(osp.join(folder, cam))
            if f.lower().endswith(IMAGE_EXTS))
        if not names:
            raise InferError(f'camera folder {osp.join(folder, cam)} has no '
                             f'image ({"/".join(IMAGE_EXTS)})')
        frames[cam] = [osp.join(folder, cam, f) for f in names]
    counts = {cam: len(files) for cam, files in frames.items()}
    if len(set(counts.values())) != 1:
        raise InferError(f'camera folders of {folder} hold different numbers '
                         f'of images: {counts}')
    sizes = {}
    for cam in cam_names:
        img = mmcv.imfrombytes(get(frames[cam][0]))
        if img is None:
            raise InferError(f'cannot decode image {frames[cam][0]}')
        sizes[cam] = img.shape[:2]
    infos = []
    for k in range(counts[cam_names[0]]):
        images = {}
        for cam in cam_names:
            frame = dict(
                img_path=frames[cam][k],
                height=sizes[cam][0],
                width=sizes[cam][1],
                **calibs[cam])
            for fid in frame_ids[1:]:
                frame[ADJACENT_KEYS.get(fid, fid)] = dict(frame)
            images[cam] = frame
        infos.append(
            dict(
                token=f'frame_{k:06d}',
                sample_idx=k,
                scene_token=osp.basename(osp.normpath(folder)),
                frame_idx=k,
                cam_names=cam_names,
                frame_ids=frame_ids,
                images=images,
                lidar_points=dict(lidar2ego=np.eye(4).tolist()),
                ego2global=np.eye(4).tolist()))
    return infos
