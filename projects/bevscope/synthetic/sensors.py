"""nuScenes' sensor rig: calibration facts, rates and timing.

The calibration is nuScenes v1.0's, as published in the ``calibrated_sensor``
table of log ``n015-2018-07-24-11-22-45+0800`` (v1.0-mini scene-0061):
translations in metres and rotations as (w, x, y, z) quaternions
sensor -> ego, camera intrinsics for the native 1600x900 images. Cameras use
the OpenCV frame (x right, y down, z forward); LIDAR_TOP has x right, y
forward, z up.
"""
from typing import Dict, List, Sequence, Tuple

import numpy as np
from nuscenes.utils.geometry_utils import transform_matrix
from pyquaternion import Quaternion

CAMERA_NAMES = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
                'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
LIDAR_NAME = 'LIDAR_TOP'
NATIVE_WIDTH, NATIVE_HEIGHT = 1600, 900
CAMERA_HZ, LIDAR_HZ, KEYFRAME_HZ = 12, 20, 2

CAMERAS: Dict[str, Dict[str, list]] = {
    'CAM_FRONT':
    dict(
        translation=[1.70079118954, 0.0159456324149, 1.51095763913],
        rotation=[
            0.4998015430569128, -0.5030316162024876, 0.4997798114386805,
            -0.49737083824542755
        ],
        camera_intrinsic=[[1266.417203046554, 0.0, 816.2670197447984],
                          [0.0, 1266.417203046554, 491.50706579294757],
                          [0.0, 0.0, 1.0]]),
    'CAM_FRONT_RIGHT':
    dict(
        translation=[1.5508477543, -0.493404796419, 1.49574800619],
        rotation=[
            0.2060347966337182, -0.2026940577919598, 0.6824507824531167,
            -0.6713610884174485
        ],
        camera_intrinsic=[[1260.8474446004698, 0.0, 807.968244525554],
                          [0.0, 1260.8474446004698, 495.3344268742088],
                          [0.0, 0.0, 1.0]]),
    'CAM_FRONT_LEFT':
    dict(
        translation=[1.52387798135, 0.494631336551, 1.50932822144],
        rotation=[
            0.6757265034669446, -0.6736266522251881, 0.21214015046209478,
            -0.21122827103904068
        ],
        camera_intrinsic=[[1272.5979470598488, 0.0, 826.6154927353808],
                          [0.0, 1272.5979470598488, 479.75165386361925],
                          [0.0, 0.0, 1.0]]),
    'CAM_BACK':
    dict(
        translation=[0.0283260309358, 0.00345136761476, 1.57910346144],
        rotation=[
            0.5037872666382278, -0.49740249788611096, -0.4941850223835201,
            0.5045496097725578
        ],
        camera_intrinsic=[[809.2209905677063, 0.0, 829.2196003259838],
                          [0.0, 809.2209905677063, 481.77842384512485],
                          [0.0, 0.0, 1.0]]),
    'CAM_BACK_LEFT':
    dict(
        translation=[1.03569100218, 0.484795032713, 1.59097014818],
        rotation=[
            0.6924185592174665, -0.7031619420114925, -0.11648342771943819,
            0.11203317912370753
        ],
        camera_intrinsic=[[1256.7414812095406, 0.0, 792.1125740759628],
                          [0.0, 1256.7414812095406, 492.7757465151356],
                          [0.0, 0.0, 1.0]]),
    'CAM_BACK_RIGHT':
    dict(
        translation=[1.0148780988, -0.480568219723, 1.56239545128],
        rotation=[
            0.12280980120078765, -0.132400842670559, -0.7004305821388234,
            0.690496031265798
        ],
        camera_intrinsic=[[1259.5137405846733, 0.0, 807.2529053838625],
                          [0.0, 1259.5137405846733, 501.19579884916527],
                          [0.0, 0.0, 1.0]]),
}
LIDAR: Dict[str, list] = dict(
    translation=[0.943713, 0.0, 1.84023],
    rotation=[
        0.7077955119163518, -0.006492242056004365, 0.010646214713995808,
        -0.7063073142877817
    ],
    camera_intrinsic=[])


def image_size(scale: float) -> Tuple[int, int]:
    """Image ``(width, height)`` at ``scale`` of nuScenes' 1600x900."""
    return (max(1, int(round(NATIVE_WIDTH * scale))),
            max(1, int(round(NATIVE_HEIGHT * scale))))


def scaled_intrinsic(name: str, scale: float) -> List[List[float]]:
    """Intrinsics of camera ``name`` for images resized by ``scale``.

    Rows 0 and 1 of K are multiplied by the exact width and height ratios
    (``W / 1600`` and ``H / 900`` after rounding the size), the convention
    of mmdet3d's resize transforms.
    """
    width, height = image_size(scale)
    k = np.array(CAMERAS[name]['camera_intrinsic'], dtype=np.float64)
    k[0] *= width / NATIVE_WIDTH
    k[1] *= height / NATIVE_HEIGHT
    return k.tolist()


def pose_matrix(translation: Sequence[float],
                rotation: Sequence[float]) -> np.ndarray:
    """(4, 4) float64 transform from a nuScenes translation and quaternion."""
    return transform_matrix(translation, Quaternion(rotation))


def yaw_quaternion(yaw: float) -> List[float]:
    """(w, x, y, z) of a rotation by ``yaw`` radians about z."""
    return [
        float(v)
        for v in Quaternion(axis=[0.0, 0.0, 1.0], angle=float(yaw)).elements
    ]


def camera_offset_us(name: str) -> int:
    """Trigger time of camera ``name`` relative to the LiDAR sweep, in us.

    nuScenes exposes each camera when the spinning LIDAR_TOP (20 Hz,
    clockwise seen from above) crosses the camera's field of view, so the
    keyframe images precede the sweep's timestamp by 0-50 ms in the order
    FRONT_LEFT, FRONT, FRONT_RIGHT, BACK_RIGHT, BACK, BACK_LEFT (CAM_FRONT
    about 35 ms before it, as in the published logs).
    """
    axis = Quaternion(CAMERAS[name]['rotation']).rotate([0.0, 0.0, 1.0])
    clockwise = np.mod(-np.arctan2(axis[1], axis[0]), 2 * np.pi)
    period = 1e6 / LIDAR_HZ
    lag = np.mod(clockwise / (2 * np.pi) * period + 0.3 * period, period)
    return int(round(lag - period))
