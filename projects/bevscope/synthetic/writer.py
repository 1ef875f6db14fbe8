"""Write the synthetic world as a nuScenes v1.0 dataset with dense depth.

Layout of ``OUT`` (all paths relative to it)::

    v1.0-mini/*.json          the 13 nuScenes tables
    samples/<CHANNEL>/...     keyframes: CAM_* .jpg, LIDAR_TOP .pcd.bin
    sweeps/<CHANNEL>/...      the frames between keyframes
    maps/<token>.png          semantic prior (road and sidewalks), 0.1 m/px
    depth_dense/<CAM>/<stem>.png     uint16, depth (camera z) * 256, 0 = sky
    instance_masks/<CAM>/<stem>.png  uint16, 0 = no actor, else an index
    instance_masks/instances.json    index -> instance token and facts
    lidar_instances/LIDAR_TOP/<stem>.bin  uint16 per point of a keyframe
                              sweep, the instance-mask index of the object
                              the return hit (0: static scene)
    camera_effects.json       the camera model: vignetting, noise and the
                              RGB gain of every image
    synthetic.json            generator settings and encodings

``<stem>`` is the file name without its extension. Every file is written to
a temporary sibling folder ``.<OUT>.tmp-<pid>`` which is renamed to ``OUT``
only once complete; a later run removes such folders of runs that were
killed (their process is gone).
"""
import functools
import hashlib
import json
import os
import os.path as osp
import re
import shutil
from dataclasses import asdict, dataclass
from multiprocessing import Pool
from typing import Dict, List, Optional, Tuple

import cv2
import numpy as np
from mmengine.utils import track_parallel_progress, track_progress
from nuscenes.utils.splits import mini_train, mini_val

from ..utils.fileio import replace_dir, staging_dir, stale_temporaries
from .camera import camera_gains, expose, vignette
from .render import LIDAR_AZIMUTH_STEPS, render_camera, render_lidar
from .sensors import (CAMERA_HZ, CAMERA_NAMES, CAMERAS, KEYFRAME_HZ, LIDAR,
                      LIDAR_HZ, LIDAR_NAME, camera_offset_us, image_size,
                      pose_matrix, scaled_intrinsic, yaw_quaternion)
from .world import (BLOCK_PITCH, MAP_SIZE, ROAD_HALF_WIDTH, SIDEWALK_WIDTH,
                    World, annotated_keyframes, build_world)

VERSION = 'v1.0-mini'
DEPTH_SCALE = 256.0
MARKER = 'synthetic.json'
INSTANCE_TABLE = 'instance_masks/instances.json'
CAMERA_TABLE = 'camera_effects.json'
LIDAR_INSTANCES = 'lidar_instances'
BASE_TIMESTAMP = 1533151000000000  # 2018-08-01 19:16:40 UTC, microseconds
SCENE_SPACING_US = 3600 * 10**6
LEAD_US = 100000  # the world's clock starts this long before the 1st sweep
LOCATION = 'boston-seaport'  # right-hand traffic, as the world
MAP_RESOLUTION = 0.1
MAX_SCENES = len(mini_train) + len(mini_val)
MAX_SECONDS = 20.0

CATEGORIES = [('animal', 1), ('human.pedestrian.adult', 2),
              ('human.pedestrian.child', 3),
              ('human.pedestrian.construction_worker', 4),
              ('human.pedestrian.personal_mobility', 5),
              ('human.pedestrian.police_officer', 6),
              ('human.pedestrian.stroller', 7),
              ('human.pedestrian.wheelchair', 8),
              ('movable_object.barrier', 9), ('movable_object.debris', 10),
              ('movable_object.pushable_pullable', 11),
              ('movable_object.trafficcone', 12),
              ('static_object.bicycle_rack', 13), ('vehicle.bicycle', 14),
              ('vehicle.bus.bendy', 15), ('vehicle.bus.rigid', 16),
              ('vehicle.car', 17), ('vehicle.construction', 18),
              ('vehicle.emergency.ambulance', 19),
              ('vehicle.emergency.police', 20), ('vehicle.motorcycle', 21),
              ('vehicle.trailer', 22), ('vehicle.truck', 23)]
ATTRIBUTES = [
    'vehicle.moving', 'vehicle.stopped', 'vehicle.parked', 'cycle.with_rider',
    'cycle.without_rider', 'pedestrian.sitting_lying_down',
    'pedestrian.standing', 'pedestrian.moving'
]
VISIBILITY = [('1', 'v0-40'), ('2', 'v40-60'), ('3', 'v60-80'),
              ('4', 'v80-100')]
TABLES = ('category', 'attribute', 'visibility', 'instance', 'sensor',
          'calibrated_sensor', 'ego_pose', 'log', 'scene', 'sample',
          'sample_data', 'sample_annotation', 'map')


@dataclass(frozen=True)
class SyntheticConfig:
    """What to generate.

    Args:
        scenes (int): number of scenes, 1 to 10 (named after v1.0-mini's
            train scenes, then its val scenes). Defaults to 4.
        val_scenes (int, optional): how many of them are val scenes, 0 to
            2 (v1.0-mini has two), leaving at most 8 train scenes. A scene
            is a pure function of ``seed`` and its index, so ``scenes=5,
            val_scenes=2`` is the default world plus a second val scene
            (scene-0916): the same training set, twice the val samples.
            Defaults to None: one val scene from 2 scenes on, two from 8.
        seconds (float): scene length, 1 to 20 s (2 Hz keyframes).
            Defaults to 8.0.
        scale (float): image size relative to 1600x900, (0, 1].
            Defaults to 0.2 (320x180).
        seed (int): seed of everything random. Defaults to 0.
        lidar_azimuth_steps (int): LiDAR columns per sweep. Defaults to
            1084 (HDL-32E at 20 Hz).
        clean (bool): the clean world: no shadows, every camera with unit
            gain, no vignetting, no noise (the options below are then
            ignored). Defaults to False.
        shadows (bool): cast shadows from the sun. Defaults to True.
        exposure_range (tuple[float, float]): range of the per-camera base
            exposure gain, 0 < low <= high <= 4. Defaults to (0.8, 1.25)
            (+-0.3 stops).
        exposure_drift (float): amplitude of the per-frame auto-exposure
            drift of the log gain, [0, 0.5]. Defaults to 0.03.
        white_balance (float): largest |log| red and blue gain relative to
            green, per camera, [0, 0.5]. Defaults to 0.05.
        vignetting (float): light lost at the image corners, [0, 0.9].
            Defaults to 0.25.
        read_noise (float): std of the signal-independent noise (fraction
            of full scale), [0, 0.1]. Defaults to 0.002.
        shot_noise (float): std of the signal-dependent noise at full
            scale (std = shot_noise * sqrt(signal)), [0, 0.1]. Defaults to
            0.008.
    """
    scenes: int = 4
    val_scenes: Optional[int] = None
    seconds: float = 8.0
    scale: float = 0.2
    seed: int = 0
    lidar_azimuth_steps: int = LIDAR_AZIMUTH_STEPS
    clean: bool = False
    shadows: bool = True
    exposure_range: Tuple[float, float] = (0.8, 1.25)
    exposure_drift: float = 0.03
    white_balance: float = 0.05
    vignetting: float = 0.25
    read_noise: float = 0.002
    shot_noise: float = 0.008

    def __post_init__(self) -> None:
        # A tuple, so that the config stays hashable (it keys a cache).
        object.__setattr__(self, 'exposure_range', tuple(self.exposure_range))

    def validate(self) -> None:
        """Raise ValueError naming the first nonsensical option."""
        if not 1 <= self.scenes <= MAX_SCENES:
            raise ValueError(f'scenes must be in [1, {MAX_SCENES}] (the '
                             f'v1.0-mini scene names), got {self.scenes}')
        low = max(0, self.scenes - len(mini_train))
        high = min(self.scenes, len(mini_val))
        if self.val_scenes is not None and not (low <= self.val_scenes <=
                                                high):
            raise ValueError(
                f'val_scenes must be in [{low}, {high}] for {self.scenes} '
                f'scenes (v1.0-mini has {len(mini_train)} train and '
                f'{len(mini_val)} val scenes), got {self.val_scenes}')
        if not 1.0 <= self.seconds <= MAX_SECONDS:
            raise ValueError(f'seconds must be in [1, {MAX_SECONDS:g}] (at '
                             f'least two keyframes), got {self.seconds}')
        if not 0.0 < self.scale <= 1.0:
            raise ValueError(f'scale must be in (0, 1], got {self.scale}')
        if self.lidar_azimuth_steps < 1:
            raise ValueError('lidar_azimuth_steps must be positive, got '
                             f'{self.lidar_azimuth_steps}')
        gain = tuple(self.exposure_range)
        if len(gain) != 2 or not 0.0 < gain[0] <= gain[1] <= 4.0:
            raise ValueError('exposure_range must be (low, high) with 0 < '
                             f'low <= high <= 4, got {self.exposure_range}')
        for name, top in (('exposure_drift', 0.5), ('white_balance', 0.5),
                          ('vignetting', 0.9), ('read_noise',
                                                0.1), ('shot_noise', 0.1)):
            value = getattr(self, name)
            if not 0.0 <= value <= top:
                raise ValueError(
                    f'{name} must be in [0, {top:g}], got {value}')

    @property
    def num_keyframes(self) -> int:
        """int: keyframes per scene."""
        return max(2, int(round(self.seconds * KEYFRAME_HZ)))

    @property
    def camera_model(self) -> bool:
        """bool: whether images go through the camera model."""
        return not self.clean


def scene_names(num: int, num_val: Optional[int] = None) -> List[str]:
    """v1.0-mini scene names for ``num`` scenes: train first, then val.

    Args:
        num (int): scenes in all, 1 to 10.
        num_val (int, optional): val scenes among them. Defaults to None:
            one from 2 scenes on, two from 8 (and as many as the 8 train
            names leave).

    Returns:
        list[str]: ``num`` names, the ``num - num_val`` train ones first.
    """
    if num_val is None:
        num_val = 0 if num < 2 else (1 if num < 8 else 2)
        num_val = max(num_val, num - len(mini_train))
    return list(mini_train[:num - num_val]) + list(mini_val[:num_val])


def traffic_profile(cfg: SyntheticConfig, scene: int) -> str:
    """Traffic of a scene (see ``world.py``).

    Val scenes are ``'mixed'``, so that the val split holds both dynamic
    samples and samples with at most one fast mover whatever the number of
    scenes; train scenes cycle through ``'busy'``, ``'quiet'`` (no fast
    mover at all) and ``'mixed'``.
    """
    if scene_names(cfg.scenes, cfg.val_scenes)[scene] in mini_val:
        return 'mixed'
    return ('busy', 'quiet', 'mixed')[scene % 3]


def _token(*parts) -> str:
    """A 32-hex-digit token, a pure function of ``parts``."""
    return hashlib.md5('/'.join(map(str, parts)).encode()).hexdigest()


@dataclass(frozen=True)
class Frame:
    """One sample_data: timestamp (us), file name, keyframe flag, sample."""
    timestamp: int
    filename: str
    is_key: bool
    sample: int


def scene_start(scene: int) -> int:
    """Timestamp (us) of the first LIDAR_TOP sweep of scene ``scene``."""
    return BASE_TIMESTAMP + scene * SCENE_SPACING_US


def world_time(scene: int, timestamp: int) -> float:
    """World clock (s) of a timestamp (us) of scene ``scene``."""
    return (timestamp - scene_start(scene) + LEAD_US) * 1e-6


def log_name(cfg: SyntheticConfig, scene: int) -> str:
    """Log (file-name prefix) of a scene."""
    name = scene_names(cfg.scenes, cfg.val_scenes)[scene]
    return f'synthetic-seed{cfg.seed}-{name}'


def timeline(cfg: SyntheticConfig, scene: int) -> Dict[str, List[Frame]]:
    """Every sample_data of a scene per channel, in time order.

    LIDAR_TOP sweeps at 20 Hz, every tenth a keyframe; cameras at 12 Hz,
    every sixth a keyframe, triggered ``camera_offset_us`` before the sweep.
    A sweep belongs to the next keyframe's sample (as in nuScenes, where
    ``get_boxes`` interpolates between the previous sample and its own).
    """
    t0 = scene_start(scene)
    log = log_name(cfg, scene)
    spans = cfg.num_keyframes - 1
    out = {}
    sensors = [(LIDAR_NAME, LIDAR_HZ, 0, 'pcd.bin')] + [
        (c, CAMERA_HZ, camera_offset_us(c), 'jpg') for c in CAMERA_NAMES
    ]
    for channel, hz, offset, ext in sensors:
        per_key = hz // KEYFRAME_HZ
        frames = []
        for j in range(spans * per_key + 1):
            ts = t0 + offset + int(round(j * 1e6 / hz))
            key = j % per_key == 0
            folder = 'samples' if key else 'sweeps'
            frames.append(
                Frame(ts, f'{folder}/{channel}/{log}__{channel}__{ts}.{ext}',
                      key, j // per_key if key else j // per_key + 1))
        out[channel] = frames
    return out


def world_duration(cfg: SyntheticConfig) -> float:
    """Length (s) of the world clock needed by a scene."""
    return (cfg.num_keyframes - 1) / KEYFRAME_HZ + 2 * LEAD_US * 1e-6


def key_times(cfg: SyntheticConfig) -> np.ndarray:
    """World times (s) of the keyframes of every scene, (K,)."""
    return LEAD_US * 1e-6 + np.arange(cfg.num_keyframes) / KEYFRAME_HZ


@functools.lru_cache(maxsize=4)
def scene_world(cfg: SyntheticConfig, scene: int) -> World:
    """The world of scene ``scene`` (cached per process)."""
    return build_world(cfg.seed, scene, world_duration(cfg),
                       traffic_profile(cfg, scene), key_times(cfg))


def ego_pose_record(world: World, scene: int,
                    timestamp: int) -> Tuple[List[float], List[float]]:
    """Ego ``translation`` and ``rotation`` (w, x, y, z) at a timestamp."""
    pose = world.ego.pose(world_time(scene, timestamp))
    return ([float(pose['xy'][0]),
             float(pose['xy'][1]), 0.0], yaw_quaternion(float(pose['yaw'])))


def stem_of(filename: str) -> Tuple[str, str]:
    """``(channel, stem)`` of a sample_data file name or path."""
    return osp.basename(
        osp.dirname(filename)), osp.basename(filename).split('.')[0]


def _write_png(path: str, image: np.ndarray) -> None:
    """Write a PNG, creating its folder; raise OSError if cv2 cannot."""
    os.makedirs(osp.dirname(path), exist_ok=True)
    if not cv2.imwrite(path, image):
        raise OSError(f'could not write {path}')


def render_task(task: dict) -> dict:
    """Render and write the frames of one channel chunk of one scene.

    Args:
        task (dict): ``cfg`` (SyntheticConfig), ``scene`` (int),
            ``channel`` (str), ``frames`` (list[Frame]), ``root`` (str,
            output folder), ``offset`` (int, added to the scene's actor
            indices in the instance masks).

    Returns:
        dict: ``scene``, ``channel`` and ``stats`` {timestamp: dict} for the
        keyframes: cameras ``own`` / ``visible`` pixels per actor index,
        LiDAR ``points`` per actor index (the returns whose ray the
        renderer ended on that actor).
    """
    cfg, scene, channel = task['cfg'], task['scene'], task['channel']
    root = task['root']
    world = scene_world(cfg, scene)
    stats = {}
    if channel == LIDAR_NAME:
        sensor = pose_matrix(LIDAR['translation'], LIDAR['rotation'])
    else:
        sensor = pose_matrix(CAMERAS[channel]['translation'],
                             CAMERAS[channel]['rotation'])
        cam2img = np.array(scaled_intrinsic(channel, cfg.scale))
        width, height = image_size(cfg.scale)
        falloff = vignette(height, width, cam2img, cfg.vignetting)
    for frame in task['frames']:
        t = world_time(scene, frame.timestamp)
        prims = world.primitives(t)
        ego = pose_matrix(*ego_pose_record(world, scene, frame.timestamp))
        path = osp.join(root, frame.filename)
        os.makedirs(osp.dirname(path), exist_ok=True)
        if channel == LIDAR_NAME:
            out = render_lidar(prims, ego @ sensor, cfg.lidar_azimuth_steps)
            out['points'].tofile(path)
            if frame.is_key:
                ids, counts = np.unique(out['instance'], return_counts=True)
                stats[frame.timestamp] = dict(points={
                    int(i): int(c)
                    for i, c in zip(ids, counts) if i > 0
                })
                inst = np.where(out['instance'] > 0,
                                out['instance'] + task['offset'], 0)
                ids_path = lidar_instance_path(root, frame.filename)
                os.makedirs(osp.dirname(ids_path), exist_ok=True)
                inst.astype(np.uint16).tofile(ids_path)
            continue
        out = render_camera(
            prims,
            ego @ sensor,
            cam2img,
            height,
            width,
            own_counts=frame.is_key,
            shadows=cfg.shadows and not cfg.clean)
        rgb = out['rgb']
        if cfg.camera_model:
            gains = camera_gains(cfg.seed, scene, channel, t,
                                 cfg.exposure_range, cfg.exposure_drift,
                                 cfg.white_balance)
            rng = np.random.default_rng([
                cfg.seed, scene,
                CAMERA_NAMES.index(channel), frame.timestamp
            ])
            rgb = expose(out['radiance'], gains, falloff, cfg.read_noise,
                         cfg.shot_noise, rng)
        if not cv2.imwrite(path, rgb[..., ::-1],
                           [cv2.IMWRITE_JPEG_QUALITY, 95]):
            raise OSError(f'could not write {path}')
        _, stem = stem_of(frame.filename)
        depth = np.round(out['depth'] * DEPTH_SCALE)
        _write_png(
            osp.join(root, 'depth_dense', channel, stem + '.png'),
            np.clip(depth, 0, 65535).astype(np.uint16))
        inst = out['instance']
        inst = np.where(inst > 0, inst + task['offset'], 0)
        _write_png(
            osp.join(root, 'instance_masks', channel, stem + '.png'),
            inst.astype(np.uint16))
        if frame.is_key:
            ids, counts = np.unique(out['instance'], return_counts=True)
            stats[frame.timestamp] = dict(
                own=out['own'],
                visible={
                    int(i): int(c)
                    for i, c in zip(ids, counts) if i > 0
                })
    return dict(scene=scene, channel=channel, stats=stats)


def lidar_instance_path(root: str, filename: str) -> str:
    """Path of the per-point instance ids of a LiDAR keyframe sweep."""
    channel, stem = stem_of(filename)
    return osp.join(root, LIDAR_INSTANCES, channel, stem + '.bin')


def camera_table(cfg: SyntheticConfig) -> dict:
    """The camera model of every image (the ``camera_effects.json``).

    Returns:
        dict: ``model`` (bool), ``vignetting``, ``read_noise``,
        ``shot_noise`` and ``gains``: image file name -> [R, G, B] gain.
    """
    on = cfg.camera_model
    table = dict(
        model=on,
        vignetting=cfg.vignetting if on else 0.0,
        read_noise=cfg.read_noise if on else 0.0,
        shot_noise=cfg.shot_noise if on else 0.0,
        gains={})
    for scene in range(cfg.scenes):
        for channel, frames in timeline(cfg, scene).items():
            if channel == LIDAR_NAME:
                continue
            for frame in frames:
                gains = camera_gains(cfg.seed, scene, channel,
                                     world_time(scene, frame.timestamp),
                                     cfg.exposure_range, cfg.exposure_drift,
                                     cfg.white_balance) if on else np.ones(3)
                table['gains'][frame.filename] = [float(g) for g in gains]
    return table


def _visibility(own: int, visible: int) -> str:
    """nuScenes visibility token of a visible / unoccluded pixel ratio."""
    frac = visible / own if own > 0 else 0.0
    return '1' if frac < 0.4 else '2' if frac < 0.6 else '3' if (
        frac < 0.8) else '4'


def build_tables(cfg: SyntheticConfig, stats: Dict[Tuple[int, str], dict],
                 offsets: List[int]) -> Tuple[Dict[str, list], dict]:
    """All nuScenes tables and the instance-index table.

    Args:
        cfg (SyntheticConfig): what was generated.
        stats (dict): ``(scene, channel) -> {timestamp: stats}`` from the
            render tasks.
        offsets (list[int]): per scene, the index offset of its actors.

    Returns:
        tuple: ``tables`` (name -> records) and ``instances`` (index as a
        string -> dict of instance_token, scene_token, category, moving).
    """
    seed = cfg.seed
    tables: Dict[str, list] = {name: [] for name in TABLES}
    tables['category'] = [
        dict(
            token=_token('category', name),
            name=name,
            description=f'nuScenes category {name}',
            index=index) for name, index in CATEGORIES
    ]
    tables['attribute'] = [
        dict(
            token=_token('attribute', name),
            name=name,
            description=f'nuScenes attribute {name}') for name in ATTRIBUTES
    ]
    tables['visibility'] = [
        dict(
            token=token,
            level=level,
            description=f'visibility of whole object is between '
            f'{level[1:].replace("-", " and ")} %')
        for token, level in VISIBILITY
    ]
    channels = (LIDAR_NAME, ) + CAMERA_NAMES
    tables['sensor'] = [
        dict(
            token=_token('sensor', ch),
            channel=ch,
            modality='lidar' if ch == LIDAR_NAME else 'camera')
        for ch in channels
    ]
    names = scene_names(cfg.scenes, cfg.val_scenes)
    map_token = _token(seed, 'map')
    instances = {}
    for scene, name in enumerate(names):
        world = scene_world(cfg, scene)
        frames = timeline(cfg, scene)
        log_token = _token(seed, scene, 'log')
        tables['log'].append(
            dict(
                token=log_token,
                logfile=log_name(cfg, scene),
                vehicle='synthetic',
                date_captured='2018-08-01',
                location=LOCATION))
        calib = {}
        for ch in channels:
            calib[ch] = _token(seed, scene, 'calibrated_sensor', ch)
            record = LIDAR if ch == LIDAR_NAME else CAMERAS[ch]
            tables['calibrated_sensor'].append(
                dict(
                    token=calib[ch],
                    sensor_token=_token('sensor', ch),
                    translation=list(record['translation']),
                    rotation=list(record['rotation']),
                    camera_intrinsic=[]
                    if ch == LIDAR_NAME else scaled_intrinsic(ch, cfg.scale)))
        sample_tokens = [
            _token(seed, scene, 'sample', k) for k in range(cfg.num_keyframes)
        ]
        scene_token = _token(seed, scene, 'scene')
        sample_ts = [f.timestamp for f in frames[LIDAR_NAME] if f.is_key]
        for k, token in enumerate(sample_tokens):
            tables['sample'].append(
                dict(
                    token=token,
                    timestamp=sample_ts[k],
                    prev=sample_tokens[k - 1] if k > 0 else '',
                    next=sample_tokens[k + 1] if k +
                    1 < len(sample_tokens) else '',
                    scene_token=scene_token))
        width, height = image_size(cfg.scale)
        for ch in channels:
            chain = frames[ch]
            sd_tokens = [
                _token(seed, scene, 'sample_data', ch, f.timestamp)
                for f in chain
            ]
            for i, (frame, token) in enumerate(zip(chain, sd_tokens)):
                translation, rotation = ego_pose_record(
                    world, scene, frame.timestamp)
                tables['ego_pose'].append(
                    dict(
                        token=token,
                        timestamp=frame.timestamp,
                        rotation=rotation,
                        translation=translation))
                is_cam = ch != LIDAR_NAME
                tables['sample_data'].append(
                    dict(
                        token=token,
                        sample_token=sample_tokens[frame.sample],
                        ego_pose_token=token,
                        calibrated_sensor_token=calib[ch],
                        timestamp=frame.timestamp,
                        fileformat='jpg' if is_cam else 'pcd',
                        is_key_frame=frame.is_key,
                        height=height if is_cam else 0,
                        width=width if is_cam else 0,
                        filename=frame.filename,
                        prev=sd_tokens[i - 1] if i > 0 else '',
                        next=sd_tokens[i + 1] if i + 1 < len(chain) else ''))
        # Annotations: each actor over the span of keyframes where it is in
        # range of the ego (at least its closest keyframe).
        key_t = np.array([world_time(scene, ts) for ts in sample_ts])
        ego_xy = world.ego.pose(key_t)['xy']
        cam_key = {
            ch: [f.timestamp for f in frames[ch] if f.is_key]
            for ch in CAMERA_NAMES
        }
        for actor in world.actors:
            span = annotated_keyframes(actor, key_t, ego_xy).tolist()
            inst_token = _token(seed, scene, 'instance', actor.index)
            category = actor.category
            attribute = actor.attribute
            ann_tokens = [
                _token(seed, scene, 'sample_annotation', actor.index, k)
                for k in span
            ]
            for i, k in enumerate(span):
                own = sum(
                    stats[(scene,
                           ch)][cam_key[ch][k]]['own'].get(actor.index, 0)
                    for ch in CAMERA_NAMES)
                visible = sum(
                    stats[(scene,
                           ch)][cam_key[ch][k]]['visible'].get(actor.index, 0)
                    for ch in CAMERA_NAMES)
                centre = actor.centre(key_t[k])
                tables['sample_annotation'].append(
                    dict(
                        token=ann_tokens[i],
                        sample_token=sample_tokens[k],
                        instance_token=inst_token,
                        visibility_token=_visibility(own, visible),
                        attribute_tokens=[_token('attribute', attribute)]
                        if attribute else [],
                        translation=[float(v) for v in centre],
                        size=[float(v) for v in actor.size],
                        rotation=yaw_quaternion(actor.yaw),
                        prev=ann_tokens[i - 1] if i > 0 else '',
                        next=ann_tokens[i + 1] if i + 1 < len(span) else '',
                        num_lidar_pts=stats[(
                            scene, LIDAR_NAME)][sample_ts[k]]['points'].get(
                                actor.index, 0),
                        num_radar_pts=0))
            tables['instance'].append(
                dict(
                    token=inst_token,
                    category_token=_token('category', category),
                    nbr_annotations=len(ann_tokens),
                    first_annotation_token=ann_tokens[0],
                    last_annotation_token=ann_tokens[-1]))
            instances[str(offsets[scene] + actor.index)] = dict(
                instance_token=inst_token,
                scene_token=scene_token,
                category=category,
                detection_class=actor.cls,
                attribute=attribute,
                moving=actor.moving,
                speed=float(np.linalg.norm(actor.velocity)))
        tables['scene'].append(
            dict(
                token=scene_token,
                log_token=log_token,
                nbr_samples=len(sample_tokens),
                first_sample_token=sample_tokens[0],
                last_sample_token=sample_tokens[-1],
                name=name,
                description=f'Synthetic street scene {scene} (seed {seed})'
                f', {world.traffic} traffic, objects of the ten detection '
                'classes'))
    tables['map'] = [
        dict(
            token=map_token,
            log_tokens=[r['token'] for r in tables['log']],
            category='semantic_prior',
            filename=f'maps/{map_token}.png')
    ]
    return tables, instances


def write_map(path: str) -> None:
    """Semantic prior mask (255 on road and sidewalks) at 0.1 m per pixel.

    Pixel (row, col) covers global ``x = (col + 0.5) * res``,
    ``y = (H - row - 0.5) * res``, as nuScenes' ``MapMask`` reads it.
    """
    n = int(round(MAP_SIZE / MAP_RESOLUTION))
    coord = (np.arange(n) + 0.5) * MAP_RESOLUTION
    near = np.abs(coord - BLOCK_PITCH * np.round(coord / BLOCK_PITCH)) < (
        ROAD_HALF_WIDTH + SIDEWALK_WIDTH)
    mask = np.logical_or.outer(near[::-1], near)
    _write_png(path, mask.astype(np.uint8) * 255)


def _check_output(out: str, overwrite: bool) -> None:
    """Refuse to replace what must not be replaced."""
    if not osp.exists(out):
        return
    if not osp.isdir(out):
        raise FileExistsError(f'output {out} exists and is not a folder')
    entries = os.listdir(out)
    if not entries:
        return
    is_dataset = MARKER in entries or VERSION in entries
    if not overwrite:
        what = 'a dataset' if is_dataset else 'files'
        raise FileExistsError(f'output folder {out} already holds {what}; '
                              'pass --overwrite (overwrite=True) to replace '
                              'it')
    if MARKER not in entries:
        raise FileExistsError(
            f'output folder {out} is not empty and was not written by this '
            f'generator (no {MARKER}); refusing to replace it even with '
            '--overwrite')


def remove_stale_temporaries(out: str) -> List[str]:
    """Clean up after runs of :func:`generate` that were killed.

    A run writes into ``.<name>.tmp-<pid>`` beside ``out`` and, while
    replacing an old dataset, briefly keeps it as ``.<name>.old-<pid>``. A
    folder of that name whose process ``pid`` is gone and that belongs to
    this user is stale: a ``tmp`` one is removed; an ``old`` one is renamed
    back to ``out`` if ``out`` is missing (the run died between the two
    renames), else removed. Each action is printed.

    Args:
        out (str): the output folder of the run.

    Returns:
        list[str]: the stale folders found.
    """
    out = osp.abspath(out)
    parent, base = osp.dirname(out), osp.basename(out)
    found = []
    for path, match in stale_temporaries(
            parent, rf'\.{re.escape(base)}\.(?P<kind>tmp|old)-(?P<pid>\d+)'):
        pid = match.group('pid')
        found.append(path)
        if match.group('kind') == 'old' and not osp.exists(out):
            os.rename(path, out)
            print(f'restored {out} from {path}, left by process {pid} '
                  '(gone) while it replaced the dataset')
        else:
            shutil.rmtree(path)
            print(f'removed stale temporary folder {path} of process {pid} '
                  '(gone; it was killed before it finished)')
    return found


def generate(out: str,
             cfg: Optional[SyntheticConfig] = None,
             workers: int = 1,
             overwrite: bool = False,
             progress: bool = True) -> str:
    """Generate a synthetic nuScenes-format dataset into ``out``.

    Args:
        out (str): output folder (created; replaced only with
            ``overwrite``, and only if this generator wrote it).
        cfg (SyntheticConfig, optional): what to generate. Defaults to
            ``SyntheticConfig()`` (4 scenes of 8 s at 320x180).
        workers (int): render processes. Defaults to 1.
        overwrite (bool): replace an existing dataset. Defaults to False.
        progress (bool): show a progress bar. Defaults to True.

    Returns:
        str: ``out``.
    """
    cfg = cfg or SyntheticConfig()
    cfg.validate()
    if workers < 1:
        raise ValueError(f'workers must be positive, got {workers}')
    out = osp.abspath(out)
    remove_stale_temporaries(out)
    _check_output(out, overwrite)
    parent = osp.dirname(out)
    os.makedirs(parent, exist_ok=True)
    tmp = staging_dir(out)
    try:
        _generate_into(tmp, cfg, workers, progress)
        replace_dir(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _generate_into(root: str, cfg: SyntheticConfig, workers: int,
                   progress: bool) -> None:
    """Render every scene into ``root`` and write the tables beside."""
    offsets, tasks = [], []
    total = 0
    for scene in range(cfg.scenes):
        offsets.append(total)
        total += len(scene_world(cfg, scene).actors)
        for channel, frames in timeline(cfg, scene).items():
            chunk = 20 if channel == LIDAR_NAME else 12
            for i in range(0, len(frames), chunk):
                tasks.append(
                    dict(
                        cfg=cfg,
                        scene=scene,
                        channel=channel,
                        frames=frames[i:i + chunk],
                        root=root,
                        offset=offsets[scene]))
    if total > 65535:
        raise ValueError(f'{total} actors do not fit uint16 instance masks')
    if progress and workers > 1:
        results = track_parallel_progress(render_task, tasks, workers)
    elif progress:
        results = track_progress(render_task, tasks)
    elif workers > 1:
        with Pool(workers) as pool:
            results = pool.map(render_task, tasks, chunksize=1)
    else:
        results = [render_task(task) for task in tasks]
    stats: Dict[Tuple[int, str], dict] = {}
    for res in results:
        stats.setdefault((res['scene'], res['channel']),
                         {}).update(res['stats'])
    tables, instances = build_tables(cfg, stats, offsets)
    os.makedirs(osp.join(root, VERSION))
    for name in TABLES:
        with open(osp.join(root, VERSION, f'{name}.json'), 'w') as f:
            json.dump(tables[name], f, indent=0)
    os.makedirs(osp.join(root, 'instance_masks'), exist_ok=True)
    with open(osp.join(root, INSTANCE_TABLE), 'w') as f:
        json.dump(instances, f, indent=1, sort_keys=True)
    with open(osp.join(root, CAMERA_TABLE), 'w') as f:
        json.dump(camera_table(cfg), f, indent=0, sort_keys=True)
    write_map(osp.join(root, tables['map'][0]['filename']))
    meta = dict(
        generator='projects.bevscope.synthetic',
        version=VERSION,
        config=asdict(cfg),
        depth_scale=DEPTH_SCALE,
        depth='uint16 PNG, camera-z depth in metres * depth_scale, '
        '0 = no depth (sky)',
        instance_masks='uint16 PNG, 0 = no actor, else a key of '
        f'{INSTANCE_TABLE}',
        lidar_instances='uint16 .bin, one per point of a keyframe LIDAR_TOP '
        'sweep in file order, 0 = static scene, else a key of '
        f'{INSTANCE_TABLE}',
        camera_effects=f'{CAMERA_TABLE}: image = radiance * gains[file] * '
        '(1 - vignetting * r^2) + noise, r = distance from the principal '
        'point / half diagonal',
        scenes=scene_names(cfg.scenes, cfg.val_scenes),
        traffic=[traffic_profile(cfg, i) for i in range(cfg.scenes)])
    with open(osp.join(root, MARKER), 'w') as f:
        json.dump(meta, f, indent=1, sort_keys=True)
