"""BEV data augmentation: turn the frame the BEV and the boxes live in.

BEVDet's "BEV data augmentation" for a BEVScope sample: the LiDAR frame, in
which the BEV grid and the boxes are defined, is turned about its z axis by
a random angle. Images, intrinsics and extrinsics stay as they are; what
changes is where each BEV cell sits in the world: ``lidar2img`` and
``lidar2ego`` (from which the model derives every other frame's BEV pose,
the history's included) are composed with the inverse turn, and the boxes
(centre, yaw, velocity) are turned with it. The BEV then sees the same
street at another orientation each time, so a detector cannot learn the
training layouts cell by cell; depth, which lives in the cameras, is
unaffected.
"""
import math
from typing import Sequence

import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS


def z_turn(angle: float) -> np.ndarray:
    """(4, 4) float64 turn by ``angle`` (rad) about z, counter-clockwise
    seen from above (x towards y), as ``LiDARInstance3DBoxes.rotate``."""
    c, s = math.cos(angle), math.sin(angle)
    turn = np.eye(4)
    turn[:2, :2] = [[c, -s], [s, c]]
    return turn


#: Default angle range: any orientation.
ROT_RANGE = (-math.pi, math.pi)


@TRANSFORMS.register_module()
class SurroundBEVRotate(BaseTransform):
    """Turn the BEV frame of a training sample by a random angle about z.

    With ``A`` the turn (new LiDAR coordinates ``p' = A p``):
    ``lidar2img' = lidar2img @ inv(A)``, ``lidar2ego' = lidar2ego @ inv(A)``,
    boxes turned by ``A`` (``LiDARInstance3DBoxes.rotate``: centre, yaw,
    velocity). Put it after ``LoadSurroundFrames``, ``SurroundResizeCrop``
    and ``LoadAnnotations3D`` and before ``ObjectRangeFilter`` (which then
    drops the boxes turned out of the grid). Training only: a test-time
    control that swaps a partner's BEV (``swap_*`` keys) is refused.

    Required Keys: lidar2img (N, 4, 4), lidar2ego (4, 4)

    Optional Keys: gt_bboxes_3d (LiDARInstance3DBoxes)

    Modified Keys: lidar2img, lidar2ego, gt_bboxes_3d

    Added Keys: bev_rotation (float, radians)

    Args:
        rot_range (Sequence[float]): ``(low, high)`` of the uniform angle,
            radians. Defaults to (-pi, pi).
    """

    def __init__(self, rot_range: Sequence[float] = ROT_RANGE) -> None:
        if len(rot_range) != 2 or rot_range[0] > rot_range[1]:
            raise ValueError(f'SurroundBEVRotate: rot_range must be (low, '
                             f'high), got {rot_range}')
        self.rot_range = tuple(float(v) for v in rot_range)

    def transform(self, results: dict) -> dict:
        if any(k.startswith('swap_') for k in results):
            raise ValueError(f'SurroundBEVRotate: sample '
                             f'{results.get("token")} carries a swap_bev '
                             f'partner; the rotation is for training only')
        angle = float(np.random.uniform(*self.rot_range))
        undo = np.linalg.inv(z_turn(angle))
        for key in ('lidar2img', 'lidar2ego'):
            value = np.asarray(results[key], np.float64)
            results[key] = (value @ undo).astype(np.float32)
        boxes = results.get('gt_bboxes_3d')
        if boxes is not None:
            boxes = boxes.clone()  # rotate() works in place
            if len(boxes):
                boxes.rotate(angle)
            results['gt_bboxes_3d'] = boxes
        results['bev_rotation'] = angle
        return results

    def __repr__(self) -> str:
        return f'{self.__class__.__name__}(rot_range={self.rot_range})'


__all__ = ['SurroundBEVRotate', 'z_turn']
