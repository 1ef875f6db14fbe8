"""nuScenes-format dataset -> BEVScope surround-view info files.

One code path serves the real nuScenes and the synthetic world: everything
is read through ``nuscenes.nuscenes.NuScenes``. The info files follow
mmdet3d 1.x's v2 layout (``dict(metainfo=..., data_list=[...])``, one entry
per keyframe with ``images``, ``lidar_points``, ``instances`` ...) so that
mmdet3d's ``NuScenesDataset`` and its detection heads read them unchanged,
and add what self-supervision needs: for each camera its ``prev`` and
``next`` frame (12 Hz sweeps, or the neighbouring keyframes) with their own
pose, calibration, path and timestamp.

For the evaluation splits the LIDAR_TOP keyframe is projected into every
camera (ego-motion compensated: LiDAR ego pose -> global -> the camera's ego
pose -> camera) and saved as sparse ``(u, v, depth)`` points per camera, one
compressed ``.npz`` per sample, with the 2D boxes and speeds of the annotated
objects.

Conventions of the written file (the project's choices):

- Matrices are nested lists of floats in ``a2b`` form (4x4); ``cam2img`` is
  the intrinsic matrix padded to 4x4.
- Image and LiDAR paths are nuScenes' ``filename`` (relative to the dataset
  root, e.g. ``samples/CAM_FRONT/x.jpg``); ``sparse_depth_path`` is relative
  to the directory of the info file.
- Timestamps are seconds.
- Speeds are the horizontal norm of ``NuScenes.box_velocity`` (m/s); an
  object whose velocity cannot be estimated (a single annotation) gets 0.
"""
import json
import os
import os.path as osp
import re
import shutil
import socket
from typing import Dict, List, Optional, Sequence, Tuple

import mmengine
import numpy as np
from mmdet3d.datasets import NuScenesDataset
from mmdet3d.datasets.convert_utils import NuScenesNameMapping
from mmengine.utils import track_parallel_progress, track_progress
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud
from nuscenes.utils.geometry_utils import transform_matrix
from nuscenes.utils.splits import create_splits_scenes
from pyquaternion import Quaternion

from ...utils import ConversionError
from ...utils.fileio import atomic_open, atomic_path, remove_stale_temporaries

INFO_FORMAT = 'bevscope-surround'
INFO_VERSION = 1
CAM_NAMES = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
             'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
ADJACENT_KEYS = {-1: 'prev', 1: 'next'}
# per-camera info keys a history frame for the temporal BEV may be read
# from: the previous keyframe (2 Hz, 0.5 s earlier), or the previous
# adjacent frame (``prev``: a 12 Hz sweep by default)
HISTORY_KEYS = ('prev_keyframe', 'prev')
# role of the written file -> nuScenes split name, per version
SPLITS = {
    'v1.0-trainval': {
        'train': 'train',
        'val': 'val'
    },
    'v1.0-mini': {
        'train': 'mini_train',
        'val': 'mini_val'
    },
    'v1.0-test': {
        'test': 'test'
    },
}
EVAL_ROLES = ('val', 'test')
LIDAR = 'LIDAR_TOP'
# bytes of one LIDAR_TOP point in a .pcd.bin: x, y, z, intensity, ring
LIDAR_POINT_BYTES = 5 * 4
# the 12 edges of a devkit box (corner order of ``Box.corners``)
BOX_EDGES = np.array([(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7),
                      (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)])


def info_filename(prefix: str, role: str) -> str:
    """Name of the info file of one split, e.g. ``bevscope_infos_val.pkl``."""
    return f'{prefix}_infos_{role}.pkl'


def pose_matrix(record: dict) -> np.ndarray:
    """4x4 float64 ``a2b`` matrix of a devkit pose record.

    Args:
        record (dict): ``ego_pose`` or ``calibrated_sensor`` record with
            ``translation`` (3,) and ``rotation`` (w, x, y, z).

    Returns:
        np.ndarray: (4, 4) sensor2ego or ego2global.
    """
    return transform_matrix(record['translation'],
                            Quaternion(record['rotation']))


def pad_intrinsics(intrinsic: Sequence[Sequence[float]]) -> np.ndarray:
    """Pad a 3x3 intrinsic matrix to the 4x4 ``cam2img``."""
    cam2img = np.eye(4)
    cam2img[:3, :3] = np.asarray(intrinsic, dtype=np.float64)
    return cam2img


def camera_names(nusc: NuScenes) -> List[str]:
    """Camera channels of a dataset: nuScenes' order first, then the rest.

    Args:
        nusc (NuScenes): The dataset tables.

    Returns:
        list[str]: Camera channel names.
    """
    cams = {s['channel'] for s in nusc.sensor if s['modality'] == 'camera'}
    return [c for c in CAM_NAMES if c in cams] + sorted(cams - set(CAM_NAMES))


def project_points(points: np.ndarray, lidar2img: np.ndarray, height: int,
                   width: int, min_depth: float) -> np.ndarray:
    """Project points into an image, keeping the nearest one per pixel.

    Pixel centres are at integer coordinates, so a point is inside the image
    when ``-0.5 <= u < width - 0.5`` (and likewise for ``v``).

    Args:
        points (np.ndarray): (M, 3) points in the source (LiDAR) frame.
        lidar2img (np.ndarray): (4, 4) source frame -> image (``cam2img @
            lidar2cam``), the third row giving the camera depth.
        height (int): Image height.
        width (int): Image width.
        min_depth (float): Points nearer than this are dropped (m).

    Returns:
        np.ndarray: (M', 3) float32 ``(u, v, depth)``, one point per pixel.
    """
    proj = points @ lidar2img[:3, :3].T + lidar2img[:3, 3]
    depth = proj[:, 2]
    front = depth > min_depth
    proj, depth = proj[front], depth[front]
    uv = proj[:, :2] / depth[:, None]
    inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < width - 0.5) &
              (uv[:, 1] >= -0.5) & (uv[:, 1] < height - 0.5))
    uv, depth = uv[inside], depth[inside]
    pixel = np.rint(uv).astype(np.int64)
    key = pixel[:, 1] * width + pixel[:, 0]
    order = np.lexsort((depth, key))  # by pixel, nearest first
    _, first = np.unique(key[order], return_index=True)
    keep = order[first]
    return np.concatenate([uv[keep], depth[keep, None]],
                          axis=1).astype(np.float32)


def project_boxes(corners: np.ndarray,
                  global2img: np.ndarray,
                  height: int,
                  width: int,
                  near: float = 0.1) -> Tuple[np.ndarray, np.ndarray]:
    """2D bounding boxes of 3D boxes, clipped at the near plane and image.

    The box edges that cross the plane ``z = near`` are cut there, so a box
    the camera stands next to still gets its visible extent.

    Args:
        corners (np.ndarray): (K, 8, 3) box corners in the global frame, in
            the devkit's ``Box.corners`` order.
        global2img (np.ndarray): (4, 4) global -> image of the camera (the
            third row gives the camera depth).
        height (int): Image height.
        width (int): Image width.
        near (float): Near plane (m). Defaults to 0.1.

    Returns:
        tuple[np.ndarray, np.ndarray]: (K', 4) float32 ``x1, y1, x2, y2``
        in pixel-centre coordinates clipped to ``[0, W-1] x [0, H-1]``, and
        the (K',) indices of the boxes that are visible.
    """
    if len(corners) == 0:
        return np.zeros((0, 4), np.float32), np.zeros(0, np.int64)
    cam = corners @ global2img[:3, :3].T + global2img[:3, 3]  # (K, 8, 3)
    a, b = cam[:, BOX_EDGES[:, 0]], cam[:, BOX_EDGES[:, 1]]  # (K, 12, 3)
    za, zb = a[..., 2:], b[..., 2:]
    crosses = (za - near) * (zb - near) < 0
    t = np.where(crosses, (near - za) / np.where(crosses, zb - za, 1), 0)
    cut = np.where(crosses, a + t * (b - a), np.nan)
    pts = np.concatenate([np.where(cam[..., 2:] >= near, cam, np.nan), cut],
                         axis=1)
    with np.errstate(invalid='ignore'):
        uv = pts[..., :2] / pts[..., 2:]
    visible = ~np.isnan(uv[..., 0]).all(axis=1)
    uv = uv[visible]
    lo = np.nanmin(uv, axis=1).clip([0, 0], [width - 1, height - 1])
    hi = np.nanmax(uv, axis=1).clip([0, 0], [width - 1, height - 1])
    nonempty = (hi > lo).all(axis=1)
    boxes = np.concatenate([lo, hi], axis=1)[nonempty].astype(np.float32)
    return boxes, np.flatnonzero(visible)[nonempty]


def save_npz_atomic(path: str, arrays: Dict[str, np.ndarray]) -> None:
    """Write a compressed ``.npz`` through a temporary file and a rename."""
    with atomic_open(path) as f:
        np.savez_compressed(f, **arrays)


def dump_atomic(obj: dict, path: str) -> None:
    """``mmengine.dump`` (pickle) through a temporary file and a rename."""
    with atomic_path(path) as tmp:
        mmengine.dump(obj, tmp, file_format='pkl')


class SampleConverter:
    """Builds the info entry (and sparse depth file) of one keyframe.

    Args:
        nusc (NuScenes): The dataset tables.
        out_dir (str): Directory of the info files; sparse depth goes to
            ``out_dir/sparse_depth/<sample token>.npz``.
        adjacent (str): ``'sweep'``: the previous / next camera sample_data
            (12 Hz); ``'keyframe'``: the camera frames of the previous /
            next sample (2 Hz). Defaults to 'sweep'.
        min_depth (float): Sparse depth points nearer than this are not
            exported (m). Defaults to 1e-3.
        overwrite_depth (bool): Recompute sparse depth files that exist
            already (otherwise a rerun resumes). Defaults to False.
        write_dir (str, optional): Where new sparse depth files are written
            (``write_dir/sparse_depth/``), e.g. a temporary folder that is
            moved into ``out_dir`` once everything succeeded; files already
            in ``out_dir`` count as done. Defaults to None (``out_dir``).
    """

    def __init__(self,
                 nusc: NuScenes,
                 out_dir: str,
                 adjacent: str = 'sweep',
                 min_depth: float = 1e-3,
                 overwrite_depth: bool = False,
                 write_dir: Optional[str] = None) -> None:
        if adjacent not in ('sweep', 'keyframe'):
            raise ValueError(f'adjacent must be "sweep" or "keyframe", '
                             f'got "{adjacent}"')
        self.nusc = nusc
        self.out_dir = out_dir
        self.write_dir = write_dir or out_dir
        self.adjacent = adjacent
        self.min_depth = min_depth
        self.overwrite_depth = overwrite_depth
        self.cam_names = camera_names(nusc)
        self.classes = NuScenesDataset.METAINFO['classes']
        self.frame_idx = {}
        for scene in nusc.scene:
            token, idx = scene['first_sample_token'], 0
            while token:
                self.frame_idx[token] = idx
                token, idx = nusc.get('sample', token)['next'], idx + 1

    def camera_frame(self, sd_token: str) -> dict:
        """Path, time, size, calibration and pose of one camera frame.

        Args:
            sd_token (str): Camera sample_data token.

        Returns:
            dict: ``img_path``, ``height``, ``width``, ``timestamp`` (s),
            ``sample_data_token``, ``is_key_frame``, ``cam2img``,
            ``cam2ego``, ``ego2global`` (4x4 lists).
        """
        sd = self.nusc.get('sample_data', sd_token)
        calib = self.nusc.get('calibrated_sensor',
                              sd['calibrated_sensor_token'])
        pose = self.nusc.get('ego_pose', sd['ego_pose_token'])
        return dict(
            img_path=sd['filename'],
            height=sd['height'],
            width=sd['width'],
            timestamp=sd['timestamp'] / 1e6,
            sample_data_token=sd_token,
            is_key_frame=sd['is_key_frame'],
            cam2img=pad_intrinsics(calib['camera_intrinsic']).tolist(),
            cam2ego=pose_matrix(calib).tolist(),
            ego2global=pose_matrix(pose).tolist())

    def adjacent_token(self, sample: dict, cam: str,
                       key: str) -> Optional[str]:
        """Camera sample_data token of the previous or next frame.

        Args:
            sample (dict): Keyframe sample record.
            cam (str): Camera channel.
            key (str): ``'prev'`` or ``'next'``.

        Returns:
            str or None: The token, None at the end of the recording.
        """
        if self.adjacent == 'sweep':
            token = self.nusc.get('sample_data', sample['data'][cam])[key]
            return token or None
        neighbour = sample[key]
        if not neighbour:
            return None
        return self.nusc.get('sample', neighbour)['data'][cam]

    def check(self, sample_token: str) -> None:
        """Check the files that the sample's info entry will point to.

        Run over every sample before anything is written: the LIDAR_TOP
        keyframe (its record and a whole number of points in its
        ``.pcd.bin``) and every camera's keyframe and previous / next
        image.

        Args:
            sample_token (str): Sample token.

        Raises:
            ConversionError: Naming the sample and the missing / broken
                file or record.
        """
        nusc = self.nusc
        sample = nusc.get('sample', sample_token)
        for channel in (LIDAR, *self.cam_names):
            if channel not in sample['data']:
                raise ConversionError(
                    f'sample {sample_token} has no {channel} keyframe in '
                    f'{osp.join(nusc.table_root, "sample_data.json")}')
        lidar = nusc.get_sample_data_path(sample['data'][LIDAR])
        if not osp.isfile(lidar):
            raise ConversionError(f'LiDAR keyframe {lidar} of sample '
                                  f'{sample_token} not found')
        size = osp.getsize(lidar)
        if size == 0 or size % LIDAR_POINT_BYTES:
            raise ConversionError(
                f'LiDAR keyframe {lidar} of sample {sample_token} is '
                f'truncated: {size} bytes is not a whole number of '
                f'{LIDAR_POINT_BYTES}-byte points (x, y, z, intensity, ring '
                f'as float32)')
        for cam in self.cam_names:
            frames = {'keyframe': sample['data'][cam]}
            for key in ADJACENT_KEYS.values():
                frames[key] = self.adjacent_token(sample, cam, key)
            for key, token in frames.items():
                if token is None:
                    continue
                path = nusc.get_sample_data_path(token)
                if not osp.isfile(path):
                    raise ConversionError(
                        f'camera image {path} not found (sample '
                        f'{sample_token}, camera {cam}, {key} frame)')

    def instances(self, sample: dict, lidar2global: np.ndarray) -> List[dict]:
        """Annotated boxes of a keyframe in its LIDAR_TOP frame.

        Args:
            sample (dict): Keyframe sample record.
            lidar2global (np.ndarray): (4, 4) LiDAR -> global at the
                keyframe's LiDAR timestamp.

        Returns:
            list[dict]: Per object ``bbox_3d`` (x, y, z, l, w, h, yaw; the
            gravity centre, mmdet3d's LiDAR box convention), ``bbox_label``,
            ``bbox_label_3d`` (-1 outside the 10 detection classes),
            ``velocity`` (vx, vy in the LiDAR frame, NaN if unknown),
            ``num_lidar_pts``, ``num_radar_pts``, ``bbox_3d_isvalid``,
            ``speed`` (m/s) and ``instance_token``.
        """
        _, boxes, _ = self.nusc.get_sample_data(sample['data'][LIDAR])
        global2lidar_rot = np.linalg.inv(lidar2global[:3, :3])
        instances = []
        for box, ann_token in zip(boxes, sample['anns']):
            ann = self.nusc.get('sample_annotation', ann_token)
            velocity = self.nusc.box_velocity(ann_token)
            speed = float(np.linalg.norm(velocity[:2]))
            name = NuScenesNameMapping.get(ann['category_name'])
            label = self.classes.index(name) if name in self.classes else -1
            velo = global2lidar_rot @ np.array([*velocity[:2], 0.0])
            instances.append(
                dict(
                    bbox_3d=[
                        *box.center, box.wlh[1], box.wlh[0], box.wlh[2],
                        box.orientation.yaw_pitch_roll[0]
                    ],
                    bbox_label=label,
                    bbox_label_3d=label,
                    velocity=velo[:2].tolist(),
                    num_lidar_pts=ann['num_lidar_pts'],
                    num_radar_pts=ann['num_radar_pts'],
                    bbox_3d_isvalid=(ann['num_lidar_pts'] +
                                     ann['num_radar_pts']) > 0,
                    speed=speed if np.isfinite(speed) else 0.0,
                    instance_token=ann['instance_token']))
        return instances

    def export_depth(self, info: dict, sample: dict, lidar2global: np.ndarray,
                     path: str) -> None:
        """Write the sparse depth and object boxes of every camera.

        Args:
            info (dict): The sample's info entry (cameras filled in).
            sample (dict): Keyframe sample record.
            lidar2global (np.ndarray): (4, 4) LiDAR -> global.
            path (str): Output ``.npz``; keys ``depth/<cam>`` (M, 3) float32
                ``(u, v, depth)`` at original resolution and ``boxes/<cam>``
                (K, 5) float32 ``x1, y1, x2, y2, speed``.
        """
        lidar_path = osp.join(self.nusc.dataroot,
                              info['lidar_points']['lidar_path'])
        points = LidarPointCloud.from_file(lidar_path).points[:3].T
        corners = np.stack(
            [self.nusc.get_box(token).corners().T
             for token in sample['anns']]) if sample['anns'] else np.zeros(
                 (0, 8, 3))
        speeds = np.array([inst['speed'] for inst in info['instances']],
                          dtype=np.float32)
        arrays = {}
        for cam, img in info['images'].items():
            global2img = np.asarray(img['cam2img']) @ np.linalg.inv(
                np.asarray(img['ego2global']) @ np.asarray(img['cam2ego']))
            arrays[f'depth/{cam}'] = project_points(points,
                                                    global2img @ lidar2global,
                                                    img['height'],
                                                    img['width'],
                                                    self.min_depth)
            boxes, idx = project_boxes(corners, global2img, img['height'],
                                       img['width'])
            arrays[f'boxes/{cam}'] = np.concatenate([boxes, speeds[idx, None]],
                                                    axis=1)
        save_npz_atomic(path, arrays)

    def __call__(self, sample_token: str, with_depth: bool) -> dict:
        """Info entry of one keyframe.

        Args:
            sample_token (str): Sample token.
            with_depth (bool): Export the sparse depth file.

        Returns:
            dict: The info entry (see :func:`create_surround_infos`).
        """
        nusc = self.nusc
        sample = nusc.get('sample', sample_token)
        lidar_sd = nusc.get('sample_data', sample['data'][LIDAR])
        lidar2ego = pose_matrix(
            nusc.get('calibrated_sensor', lidar_sd['calibrated_sensor_token']))
        ego2global = pose_matrix(
            nusc.get('ego_pose', lidar_sd['ego_pose_token']))
        lidar2global = ego2global @ lidar2ego
        images = {}
        for cam in self.cam_names:
            img = self.camera_frame(sample['data'][cam])
            cam2global = np.asarray(img['ego2global']) @ np.asarray(
                img['cam2ego'])
            lidar2cam = np.linalg.inv(cam2global) @ lidar2global
            img['lidar2cam'] = lidar2cam.tolist()
            for key in ADJACENT_KEYS.values():
                token = self.adjacent_token(sample, cam, key)
                img[key] = self.camera_frame(token) if token else None
            prev = sample['prev']
            img['prev_keyframe'] = None if not prev else self.camera_frame(
                nusc.get('sample', prev)['data'][cam])
            images[cam] = img
        instances = self.instances(sample, lidar2global)
        info = dict(
            token=sample_token,
            scene_token=sample['scene_token'],
            frame_idx=self.frame_idx[sample_token],
            timestamp=sample['timestamp'] / 1e6,
            ego2global=ego2global.tolist(),
            lidar_points=dict(
                num_pts_feats=5,
                lidar_path=lidar_sd['filename'],
                lidar2ego=lidar2ego.tolist(),
                sample_data_token=lidar_sd['token'],
                timestamp=lidar_sd['timestamp'] / 1e6),
            images=images,
            instances=instances,
            object_speeds=[inst['speed'] for inst in instances])
        if with_depth:
            rel = osp.join('sparse_depth', f'{sample_token}.npz')
            path = osp.join(self.out_dir, rel)
            if self.overwrite_depth or not osp.exists(path):
                self.export_depth(info, sample, lidar2global,
                                  osp.join(self.write_dir, rel))
            info['sparse_depth_path'] = rel
        return info


def ego_motion(info: dict) -> Dict[str, float]:
    """Smallest ego displacement (m) to the previous / next frame.

    Args:
        info (dict): An info entry.

    Returns:
        dict: ``prev`` and ``next``: the minimum over cameras of the
        distance between the ego positions of the target frame and that
        neighbour; missing when some camera has no such neighbour.
    """
    motion = {}
    for key in ADJACENT_KEYS.values():
        dists = []
        for img in info['images'].values():
            if img[key] is None:
                break
            here = np.asarray(img['ego2global'])[:3, 3]
            there = np.asarray(img[key]['ego2global'])[:3, 3]
            dists.append(float(np.linalg.norm(there - here)))
        else:
            motion[key] = min(dists)
    return motion


def filter_frames(infos: List[dict], min_ego_motion: float,
                  drop: bool) -> Tuple[List[dict], Dict[str, int]]:
    """Drop frames without a neighbour, and static ones (SurroundDepth).

    Args:
        infos (list[dict]): Info entries.
        min_ego_motion (float): A frame is static when the ego moved less
            than this (m) to either neighbour.
        drop (bool): Drop the frames; otherwise only count them.

    Returns:
        tuple[list[dict], dict]: The kept entries and the counts
        ``num_no_adjacent`` and ``num_static``.
    """
    kept, no_adjacent, static = [], 0, 0
    for info in infos:
        motion = ego_motion(info)
        if len(motion) < len(ADJACENT_KEYS):
            no_adjacent += 1
            if drop:
                continue
        elif min(motion.values()) < min_ego_motion:
            static += 1
            if drop:
                continue
        kept.append(info)
    return kept, dict(num_no_adjacent=no_adjacent, num_static=static)


def split_samples(nusc: NuScenes, split: str) -> List[str]:
    """Sample tokens of a devkit split, scene by scene in time order.

    Scenes whose first keyframe files are missing (a partial download) are
    skipped with a message.

    Args:
        nusc (NuScenes): The dataset tables.
        split (str): Devkit split name (``train``, ``mini_val``, ...).

    Returns:
        list[str]: Sample tokens.
    """
    names = set(create_splits_scenes()[split])
    tokens, missing = [], 0
    for scene in nusc.scene:
        if scene['name'] not in names:
            continue
        first = nusc.get('sample', scene['first_sample_token'])
        files = [nusc.get_sample_data_path(t) for t in first['data'].values()]
        if not all(osp.exists(f) for f in files):
            missing += 1
            continue
        token = scene['first_sample_token']
        while token:
            tokens.append(token)
            token = nusc.get('sample', token)['next']
    if missing:
        print(f'split {split}: skipped {missing} scenes with missing files')
    return tokens


def _broken_table(table_root: str) -> Optional[str]:
    """The first ``.json`` table of a folder that does not parse."""
    for name in sorted(os.listdir(table_root)):
        path = osp.join(table_root, name)
        if not name.endswith('.json'):
            continue
        try:
            with open(path) as f:
                json.load(f)
        except json.JSONDecodeError:
            return path
    return None


def load_tables(root_path: str, version: str) -> NuScenes:
    """Load the devkit tables, naming the folder or file at fault.

    Args:
        root_path (str): Dataset root (holds ``<version>/``).
        version (str): nuScenes version.

    Returns:
        NuScenes: The tables.

    Raises:
        ConversionError: The root or the version folder is missing, or a
            table is missing, truncated or inconsistent.
    """
    table_root = osp.join(root_path, version)
    if not osp.isdir(root_path):
        raise ConversionError(f'dataset root {root_path} not found')
    if not osp.isdir(table_root):
        found = sorted(
            d for d in os.listdir(root_path)
            if d.startswith('v1.0-') and osp.isdir(osp.join(root_path, d)))
        hint = (f'; it has {", ".join(found)} (pick it with --version)'
                if found else ' (is it a nuScenes dataset root?)')
        raise ConversionError(f'nuScenes {version} tables {table_root} not '
                              f'found in {root_path}{hint}')
    try:
        return NuScenes(version=version, dataroot=root_path, verbose=False)
    except json.JSONDecodeError as err:
        path = _broken_table(table_root) or table_root
        raise ConversionError(f'table {path} is not valid JSON (truncated?): '
                              f'{err}') from err
    except FileNotFoundError as err:
        raise ConversionError(
            f'table {err.filename} not found: the {version} tables in '
            f'{table_root} are incomplete') from err
    except Exception as err:  # the devkit's own errors name no file
        raise ConversionError(f'cannot load the nuScenes {version} tables in '
                              f'{table_root}: {type(err).__name__}: '
                              f'{err}') from err


def _first_missing(path: str) -> Optional[str]:
    """The outermost folder of ``path`` that does not exist yet, if any."""
    missing = None
    path = osp.abspath(path)
    while not osp.exists(path):
        missing, path = path, osp.dirname(path)
    return missing


def _staging_name(info_prefix: str) -> str:
    """Name of this run's temporary output folder (hidden)."""
    return f'.{info_prefix}_infos.tmp-{socket.gethostname()}-{os.getpid()}'


def remove_stale_staging(out_dir: str, info_prefix: str) -> List[str]:
    """Remove temporary output folders left by killed runs of this host.

    A folder is stale when its name is that of :func:`_staging_name` with
    this host's name and its process is gone
    (:func:`~projects.bevscope.utils.fileio.stale_temporaries`).

    Args:
        out_dir (str): The output folder.
        info_prefix (str): Info file prefix of the runs.

    Returns:
        list[str]: The removed folders.
    """
    return remove_stale_temporaries(
        out_dir, rf'\.{re.escape(info_prefix)}_infos\.tmp-'
        rf'{re.escape(socket.gethostname())}-(?P<pid>\d+)')


def _commit(staging: str, out_dir: str, names: Sequence[str]) -> None:
    """Move the staged sparse depth files, then the info files, in place.

    Each move is a rename within ``out_dir``'s file system; the info files,
    which point to the depth files, come last.
    """
    src = osp.join(staging, 'sparse_depth')
    dst = osp.join(out_dir, 'sparse_depth')
    os.makedirs(dst, exist_ok=True)
    for name in os.listdir(src):
        os.replace(osp.join(src, name), osp.join(dst, name))
    for name in names:
        os.replace(osp.join(staging, name), osp.join(out_dir, name))


# the converter of the current run, inherited by forked workers
_WORKER: Dict[str, SampleConverter] = {}


def _init_worker(root_path: str, version: str, kwargs: dict) -> None:
    """Pool initializer: load the tables unless inherited by fork."""
    if 'converter' not in _WORKER:
        _WORKER['converter'] = SampleConverter(
            load_tables(root_path, version), **kwargs)


def _convert(task: Tuple[str, bool]) -> dict:
    """Convert one sample with the worker's converter."""
    return _WORKER['converter'](*task)


def create_surround_infos(root_path: str,
                          out_dir: Optional[str] = None,
                          version: str = 'v1.0-trainval',
                          workers: int = 0,
                          adjacent: str = 'sweep',
                          info_prefix: str = 'bevscope',
                          min_ego_motion: float = 0.1,
                          filter_roles: Sequence[str] = ('train', ),
                          overwrite_depth: bool = False) -> Dict[str, str]:
    """Write the info files of every split of a nuScenes version.

    Each entry of ``data_list`` holds mmdet3d's v2 fields - ``token``,
    ``sample_idx``, ``timestamp``, ``ego2global`` (LiDAR keyframe),
    ``lidar_points`` (``lidar_path``, ``lidar2ego``, ``num_pts_feats``,
    ``sample_data_token``, ``timestamp``), ``images`` (per camera
    ``img_path``, ``height``, ``width``, ``cam2img``, ``cam2ego``,
    ``ego2global`` at that camera's timestamp, ``lidar2cam`` (keyframe LiDAR
    -> this camera, ego-motion compensated), ``sample_data_token``,
    ``timestamp``, ``is_key_frame``), ``instances`` -
    and ``scene_token``, ``frame_idx`` (index of the keyframe in its scene),
    ``object_speeds``, per camera ``prev`` / ``next`` (the same per-frame
    fields, or None at a recording's end) and ``prev_keyframe`` (the
    camera's frame of the previous keyframe, a history frame for the
    temporal BEV; None at a scene start) and, for val/test,
    ``sparse_depth_path``.

    Args:
        root_path (str): Dataset root (holds ``<version>/``, ``samples/``,
            ``sweeps/``).
        out_dir (str, optional): Where to write; defaults to ``root_path``.
        version (str): ``v1.0-trainval``, ``v1.0-mini`` or ``v1.0-test``.
            Defaults to 'v1.0-trainval'.
        workers (int): Parallel processes; 0 or 1 converts in this process.
            Defaults to 0.
        adjacent (str): ``'sweep'`` or ``'keyframe'`` neighbours. Defaults
            to 'sweep'.
        info_prefix (str): File name prefix. Defaults to 'bevscope'.
        min_ego_motion (float): Frames where the ego moved less than this
            (m) to either neighbour are static. Defaults to 0.1.
        filter_roles (Sequence[str]): Splits from which frames without a
            neighbour and static frames are dropped; the others keep every
            keyframe (the evaluation protocol uses all 6019 val samples)
            and only count them. Defaults to ('train', ).
        overwrite_depth (bool): Recompute existing sparse depth files.
            Defaults to False.

    Returns:
        dict[str, str]: Split role (``train``/``val``/``test``) -> path of
        the written info file.

    Raises:
        ConversionError: Bad input, in one line naming the file or token:
            the root, version folder or a table missing or truncated (see
            :func:`load_tables`), a sample without its LiDAR keyframe, a
            truncated ``.pcd.bin`` or a missing image (see
            :meth:`SampleConverter.check`), an unwritable ``out_dir``.

    All or nothing: the tables and every sample's files are checked before
    anything is written; the outputs (info files and new sparse depth
    files) are written into a hidden temporary folder in ``out_dir`` and
    moved in place only when every split succeeded. After a failure the
    temporary folder is removed and the old outputs are as they were; a
    folder left by a killed run is removed by the next run (recognised by
    its name, this host and a process id that is gone).
    """
    if version not in SPLITS:
        raise ConversionError(f'unknown version "{version}"; expected one of '
                              f'{", ".join(SPLITS)}')
    out_dir = out_dir or root_path
    nusc = load_tables(root_path, version)
    # validate first: every file the infos will point to
    split_tokens = {
        role: split_samples(nusc, split)
        for role, split in SPLITS[version].items()
    }
    converter = SampleConverter(
        nusc, out_dir, adjacent=adjacent, overwrite_depth=overwrite_depth)
    for tokens in split_tokens.values():
        for token in tokens:
            converter.check(token)
    # write after, into a temporary folder moved in place at the end
    created = _first_missing(out_dir)
    try:
        os.makedirs(out_dir, exist_ok=True)
        for stale in remove_stale_staging(out_dir, info_prefix):
            print(f'removed {stale}, the temporary folder of a stopped run')
        staging = osp.join(out_dir, _staging_name(info_prefix))
        os.makedirs(osp.join(staging, 'sparse_depth'))
    except OSError as err:
        raise ConversionError(f'cannot write to {out_dir}: {err}') from err
    kwargs = dict(
        out_dir=out_dir,
        adjacent=adjacent,
        overwrite_depth=overwrite_depth,
        write_dir=staging)
    converter.write_dir = staging
    _WORKER['converter'] = converter
    staged, done = {}, False
    try:
        for role, split in SPLITS[version].items():
            tokens = split_tokens[role]
            tasks = [(token, role in EVAL_ROLES) for token in tokens]
            print(f'{version} {role} ({split}): {len(tasks)} keyframes')
            if not tasks:
                print(f'warning: split {split} has no samples in {root_path}')
                infos = []
            elif workers > 1:
                infos = track_parallel_progress(
                    _convert,
                    tasks,
                    workers,
                    initializer=_init_worker,
                    initargs=(root_path, version, kwargs),
                    chunksize=4)
            else:
                infos = track_progress(_convert, tasks)
            kept, counts = filter_frames(infos, min_ego_motion, role
                                         in filter_roles)
            for idx, info in enumerate(kept):
                info['sample_idx'] = idx
            dropped = role in filter_roles
            print(f'{role}: {counts["num_no_adjacent"]} frames without '
                  f'prev/next, {counts["num_static"]} static (ego moved < '
                  f'{min_ego_motion} m); {"dropped" if dropped else "kept"}'
                  f', {len(kept)} samples written')
            metainfo = dict(
                dataset='nuscenes',
                version=version,
                info_format=INFO_FORMAT,
                info_version=INFO_VERSION,
                split=role,
                nuscenes_split=split,
                adjacent=adjacent,
                cam_names=list(converter.cam_names),
                categories={
                    c: i
                    for i, c in enumerate(converter.classes)
                },
                min_ego_motion=min_ego_motion,
                frames_dropped=dropped,
                num_keyframes=len(infos),
                num_samples=len(kept),
                has_sparse_depth=role in EVAL_ROLES,
                **counts)
            name = info_filename(info_prefix, role)
            dump_atomic(
                dict(metainfo=metainfo, data_list=kept),
                osp.join(staging, name))
            staged[role] = name
        _commit(staging, out_dir, list(staged.values()))
        done = True
    finally:
        _WORKER.clear()
        shutil.rmtree(staging, ignore_errors=True)
        if not done and created is not None:
            shutil.rmtree(created, ignore_errors=True)
    written = {}
    for role, name in staged.items():
        written[role] = osp.join(out_dir, name)
        print(f'wrote {written[role]}')
    return written
