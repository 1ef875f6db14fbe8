"""The model benchmark's batch: one sample of nuScenes' camera rig.

Every camera of a config, the frames its dataloader gives (the history
frame last), random smooth images, and for a joint model random boxes.
"""
from typing import List, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.structures import Det3DDataSample, LiDARInstance3DBoxes
from mmengine.structures import InstanceData
from pyquaternion import Quaternion

from ..synthetic.sensors import CAMERAS, LIDAR, NATIVE_HEIGHT, NATIVE_WIDTH

#: The inputs that hold one entry per frame (sliced to the test frames).
FRAME_KEYS = ('imgs', 'imgs_raw', 'cam2img', 'cam2ego', 'ego2global')
#: Boxes per class in a joint (detection) model's training batch.
BOXES_PER_CLASS = 3
#: Sweeps (12 Hz) per keyframe (2 Hz): where a history frame lies in time.
SWEEPS_PER_KEYFRAME = 6


def history_ids(loader_cfg) -> list:
    """Frame ids of a dataloader's samples, the history frame last."""
    ids = list(loader_cfg.dataset.frame_ids)
    history = loader_cfg.dataset.get('history_frame')
    return ids + ([history] if history else [])


def frame_time(frame_id: Union[int, str]) -> float:
    """Time of a frame in sweeps (the history frame: one keyframe back)."""
    if isinstance(frame_id, str):
        return -SWEEPS_PER_KEYFRAME if frame_id == 'prev_keyframe' else -1
    return float(frame_id)


def rig_batch(cam_names: Sequence[str], frame_ids: Sequence[int], h: int,
              w: int, device: str) -> dict:
    """Preprocessed inputs of one sample with nuScenes' camera rig.

    The ego drives forward at 5 m per frame step; images are random smooth
    textures (their content does not change the cost).

    Args:
        cam_names (Sequence[str]): Cameras of the rig, N.
        frame_ids (Sequence[int]): Frames of the sample, T.
        h (int): Image height.
        w (int): Image width.
        device (str): Where the tensors go.

    Returns:
        dict: ``imgs`` and ``imgs_raw`` (1, N, T, 3, h, w), ``cam2img``,
        ``cam2ego`` and ``ego2global`` (1, N, T, 4, 4), ``lidar2img``
        (1, N, 4, 4), ``lidar2ego`` and ``lidar_ego2global`` (1, 4, 4).
    """

    def mat(calib):
        m = np.eye(4, dtype=np.float32)
        m[:3, :3] = Quaternion(calib['rotation']).rotation_matrix
        m[:3, 3] = calib['translation']
        return m

    n, t = len(cam_names), len(frame_ids)
    cam2ego = np.stack([mat(CAMERAS[c]) for c in cam_names])
    cam2img = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    for i, cam in enumerate(cam_names):
        k = np.array(CAMERAS[cam]['camera_intrinsic'], dtype=np.float32)
        k[0] *= w / NATIVE_WIDTH  # resize the native image to (h, w)
        k[1] *= w / NATIVE_WIDTH
        k[1, 2] -= (NATIVE_HEIGHT * w / NATIVE_WIDTH - h) / 2  # centre crop
        cam2img[i, :3, :3] = k
    ego2global = np.tile(np.eye(4, dtype=np.float32), (t, 1, 1))
    ego2global[:, 0, 3] = 5.0 * np.array([frame_time(f) for f in frame_ids],
                                         dtype=np.float32)
    lidar2ego = mat(LIDAR)
    lidar2img = cam2img @ np.linalg.inv(cam2ego) @ np.linalg.inv(
        ego2global[0]) @ ego2global[0] @ lidar2ego

    raw = torch.rand(1, n, t, 3, h // 16, w // 16)
    raw = F.interpolate(raw.flatten(0, 2), (h, w), mode='bilinear')
    raw = raw.view(1, n, t, 3, h, w)
    mean = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    per_frame = np.broadcast_to  # (N, T, 4, 4) from (N, 4, 4) or (T, 4, 4)
    inputs = dict(
        imgs=(raw - mean) / std,
        imgs_raw=raw,
        cam2img=per_frame(cam2img[:, None], (n, t, 4, 4)),
        cam2ego=per_frame(cam2ego[:, None], (n, t, 4, 4)),
        ego2global=per_frame(ego2global[None], (n, t, 4, 4)),
        lidar2img=lidar2img,
        lidar2ego=lidar2ego,
        lidar_ego2global=ego2global[0])
    return {
        k: (v if torch.is_tensor(v) else torch.from_numpy(
            np.ascontiguousarray(v, dtype=np.float32))[None]).to(device)
        for k, v in inputs.items()
    }


def samples(cam_names: Sequence[str],
            frame_ids: Sequence[int],
            h: int,
            w: int,
            frame_idx: int = 0,
            num_classes: int = 0,
            device: str = 'cpu') -> List:
    """One data sample, keyframe ``frame_idx`` of one scene.

    With ``num_classes`` (a detection head), ``gt_instances_3d`` holds
    ``BOXES_PER_CLASS`` car-sized LiDAR boxes with velocity per class,
    within 40 m.

    Returns:
        list[Det3DDataSample]: The one sample.
    """
    sample = Det3DDataSample(
        metainfo=dict(
            cam_names=list(cam_names),
            frame_ids=list(frame_ids),
            img_shape=(h, w),
            token=f'benchmark-{frame_idx}',
            scene_token='benchmark',
            frame_idx=frame_idx))
    if num_classes:
        k = BOXES_PER_CLASS * num_classes
        gen = torch.Generator().manual_seed(frame_idx)
        boxes = torch.cat([
            80 * torch.rand(k, 2, generator=gen) - 40,
            torch.zeros(k, 1),
            torch.tensor([[4.0, 2.0, 1.5]]).expand(k, 3),
            6.3 * torch.rand(k, 1, generator=gen),
            torch.zeros(k, 2)
        ], 1)
        sample.gt_instances_3d = InstanceData(
            bboxes_3d=LiDARInstance3DBoxes(boxes.to(device), box_dim=9),
            labels_3d=torch.arange(k, device=device) % num_classes)
    return [sample]
