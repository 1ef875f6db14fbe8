"""Surround depth as one point cloud in the ego frame, and PLY files."""
from typing import Dict, Tuple

import numpy as np
import torch
from torch import Tensor

from ..models.geometry import backproject, inverse
from ..utils.fileio import atomic_open

PLY_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('red', 'u1'),
                      ('green', 'u1'), ('blue', 'u1')])


def depth_to_points(depth: Tensor, cam2img: Tensor, cam2ref: Tensor) -> Tensor:
    """Lift every pixel of N depth maps into one reference frame.

    Args:
        depth (Tensor): (N, H, W) depth (camera z) in metres.
        cam2img (Tensor): (N, 4, 4) intrinsics at the depth maps'
            resolution.
        cam2ref (Tensor): (N, 4, 4) camera -> reference frame (e.g. the
            ego frame of the keyframe: ``inv(ref2global) @ ego2global_cam
            @ cam2ego``).

    Returns:
        Tensor: (N, H, W, 3) points in the reference frame, float32.
    """
    if depth.dim() != 3:
        raise ValueError(f'depth must be (N, H, W), got {tuple(depth.shape)}')
    n, h, w = depth.shape
    for name, mat in (('cam2img', cam2img), ('cam2ref', cam2ref)):
        if tuple(mat.shape) != (n, 4, 4):
            raise ValueError(f'{name} must be ({n}, 4, 4), got '
                             f'{tuple(mat.shape)}')
    depth = depth.float()
    cam2img = cam2img.to(depth.device, torch.float32)
    cam = backproject(depth[:, None], inverse(cam2img))
    ref = cam2ref.to(depth.device, torch.float32) @ cam
    return ref[:, :3].transpose(1, 2).reshape(n, h, w, 3)


def surround_point_cloud(
        depth: Tensor, images: Tensor, cam2img: Tensor, cam2ref: Tensor,
        depth_range: Tuple[float, float]) -> Dict[str, Tensor]:
    """The fused, coloured point cloud of all cameras.

    A pixel becomes a point when ``depth_range[0] < depth <
    depth_range[1]`` (the evaluation range); farther points and the sky are
    dropped.

    Args:
        depth (Tensor): (N, H, W) depth in metres.
        images (Tensor): (N, H, W, 3) uint8 RGB of the same pixels.
        cam2img (Tensor): (N, 4, 4) intrinsics at that resolution.
        cam2ref (Tensor): (N, 4, 4) camera -> reference (ego) frame.
        depth_range (tuple[float, float]): Open interval of kept depths.

    Returns:
        dict: ``xyz`` (M, 3) float32, ``rgb`` (M, 3) uint8, ``valid`` (N, H,
        W) bool (which pixels became points), all on the CPU.
    """
    if tuple(images.shape) != (*depth.shape, 3):
        raise ValueError(f'images must be {(*depth.shape, 3)}, got '
                         f'{tuple(images.shape)}')
    xyz = depth_to_points(depth, cam2img, cam2ref).cpu()
    depth = depth.cpu()
    valid = (depth > depth_range[0]) & (depth < depth_range[1])
    valid &= torch.isfinite(xyz).all(-1)
    return dict(
        xyz=xyz[valid], rgb=images.cpu()[valid].to(torch.uint8), valid=valid)


def write_ply(path: str, xyz: np.ndarray, rgb: np.ndarray) -> None:
    """Write a binary little-endian PLY of coloured points, atomically.

    Args:
        path (str): Output file.
        xyz (np.ndarray): (M, 3) positions (stored as float32).
        rgb (np.ndarray): (M, 3) uint8 colours.
    """
    xyz = np.asarray(xyz).reshape(-1, 3)
    rgb = np.asarray(rgb).reshape(-1, 3)
    if len(xyz) != len(rgb):
        raise ValueError(f'{len(xyz)} points but {len(rgb)} colours')
    data = np.empty(len(xyz), PLY_DTYPE)
    for i, axis in enumerate('xyz'):
        data[axis] = xyz[:, i]
    for i, channel in enumerate(('red', 'green', 'blue')):
        data[channel] = rgb[:, i]
    header = ('ply\nformat binary_little_endian 1.0\n'
              f'element vertex {len(data)}\n'
              'property float x\nproperty float y\nproperty float z\n'
              'property uchar red\nproperty uchar green\n'
              'property uchar blue\nend_header\n')
    with atomic_open(path) as f:
        f.write(header.encode('ascii'))
        f.write(data.tobytes())


def read_ply(path: str) -> Tuple[np.ndarray, np.ndarray]:
    """Read a PLY written by :func:`write_ply`.

    Args:
        path (str): The file.

    Returns:
        tuple[np.ndarray, np.ndarray]: ``xyz`` (M, 3) float32 and ``rgb``
        (M, 3) uint8.
    """
    with open(path, 'rb') as f:
        blob = f.read()
    end = blob.find(b'end_header\n')
    if not blob.startswith(b'ply\n') or end < 0:
        raise ValueError(f'{path} is not a PLY file')
    header = blob[:end].decode('ascii').splitlines()
    if 'format binary_little_endian 1.0' not in header:
        raise ValueError(f'{path}: only binary little-endian PLY is read')
    count = [int(h.split()[2]) for h in header if h.startswith('element ')]
    data = np.frombuffer(
        blob, PLY_DTYPE, count=count[0], offset=end + len(b'end_header\n'))
    xyz = np.stack([data[a] for a in 'xyz'], 1)
    rgb = np.stack([data[c] for c in ('red', 'green', 'blue')], 1)
    return xyz, rgb
