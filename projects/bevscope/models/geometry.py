"""Pure tensor geometry for self-supervised depth.

Every function is batched over leading dimensions, runs on any device and
keeps the dtype of its inputs. Conventions:

* Pixel ``(u, v)`` has its centre at the integer coordinates, ``u`` in
  ``[0, W - 1]`` from left to right, ``v`` in ``[0, H - 1]`` from top to
  bottom; the image covers ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``. This is
  ``grid_sample(..., align_corners=False)``.
* Camera frame: x right, y down, z forward (depth is z, not ray length).
* Matrices are 4x4 in ``a2b`` form: ``cam2img`` (intrinsics padded to 4x4),
  ``cam2ego``; a relative motion ``T_src_from_tgt`` maps homogeneous points in
  the target camera frame to the source camera frame.

Projection and back-projection run with autocast disabled and in at least
float32: bfloat16 keeps 8 bits of mantissa, so pixel coordinates of a
640-pixel-wide image would be off by up to 2 pixels.
"""
from typing import Dict, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor


class ScaledDepth(NamedTuple):
    """Disparity rescaled to ``[1 / max_depth, 1 / min_depth]`` and depth."""
    scaled_disp: Tensor
    depth: Tensor


class PoseVec(NamedTuple):
    """A rigid motion as axis-angle (..., 3) and translation (..., 3)."""
    axisangle: Tensor
    translation: Tensor


def at_least_fp32(x: Tensor) -> Tensor:
    """Promote half/bfloat16 to float32; keep float32 and float64.

    Args:
        x (Tensor): Any floating tensor.

    Returns:
        Tensor: ``x`` as float32 if it was half or bfloat16, else ``x``.
    """
    return x.float() if x.dtype in (torch.float16, torch.bfloat16) else x


def no_autocast(x: Tensor) -> torch.autocast:
    """A context manager that disables autocast on the device of ``x``.

    Args:
        x (Tensor): Gives the device type.

    Returns:
        torch.autocast: Use as ``with no_autocast(x): ...``.
    """
    return torch.autocast(device_type=x.device.type, enabled=False)


def inverse(mat: Tensor) -> Tensor:
    """Invert square matrices in at least float32, return the input dtype.

    Args:
        mat (Tensor): (..., K, K) invertible matrices.

    Returns:
        Tensor: (..., K, K) inverses, dtype of ``mat``.
    """
    with no_autocast(mat):
        return torch.linalg.inv(at_least_fp32(mat)).to(mat.dtype)


def disp_to_depth(disp: Tensor, min_depth: float,
                  max_depth: float) -> ScaledDepth:
    """Map a sigmoid output in [0, 1] to depth in [min_depth, max_depth].

    Disparity is affine in the sigmoid: ``disp = 0`` gives ``max_depth`` and
    ``disp = 1`` gives ``min_depth``.

    Args:
        disp (Tensor): (...) network disparity in [0, 1].
        min_depth (float): Nearest depth, metres.
        max_depth (float): Farthest depth, metres.

    Returns:
        ScaledDepth: ``scaled_disp`` (...) in [1 / max_depth, 1 / min_depth]
        and ``depth`` (...) = 1 / scaled_disp.
    """
    min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
    scaled_disp = min_disp + (max_disp - min_disp) * disp
    return ScaledDepth(scaled_disp, 1.0 / scaled_disp)


def depth_to_disp(depth: Tensor, min_depth: float, max_depth: float) -> Tensor:
    """Inverse of :func:`disp_to_depth`: depth to the sigmoid disparity.

    Args:
        depth (Tensor): (...) depth in metres, positive.
        min_depth (float): Nearest depth, metres.
        max_depth (float): Farthest depth, metres.

    Returns:
        Tensor: (...) disparity, in [0, 1] for depth in range.
    """
    min_disp, max_disp = 1.0 / max_depth, 1.0 / min_depth
    return (1.0 / depth - min_disp) / (max_disp - min_disp)


def pixel_grid(height: int, width: int, like: Tensor) -> Tensor:
    """Homogeneous pixel centres, row-major.

    Args:
        height (int): Image height H.
        width (int): Image width W.
        like (Tensor): Gives device and dtype.

    Returns:
        Tensor: (3, H * W) rows u, v, 1; column ``v * W + u``.
    """
    kwargs = dict(device=like.device, dtype=like.dtype)
    v, u = torch.meshgrid(
        torch.arange(height, **kwargs),
        torch.arange(width, **kwargs),
        indexing='ij')
    u, v = u.flatten(), v.flatten()
    return torch.stack([u, v, torch.ones_like(u)])


def backproject(depth: Tensor, inv_K: Tensor) -> Tensor:
    """Lift every pixel to a 3D point in its camera frame.

    Args:
        depth (Tensor): (B, 1, H, W) depth (z) in metres.
        inv_K (Tensor): (B, 4, 4) inverse of ``cam2img`` at this resolution.

    Returns:
        Tensor: (B, 4, H * W) homogeneous points in the camera frame,
        column ``v * W + u``; dtype of ``depth`` (computed in >= float32).
    """
    b, _, h, w = depth.shape
    with no_autocast(depth):
        d = at_least_fp32(depth)
        rays = inv_K[:, :3, :3].to(d.dtype) @ pixel_grid(h, w, d)
        xyz = rays * d.reshape(b, 1, h * w)
        points = torch.cat([xyz, torch.ones_like(xyz[:, :1])], dim=1)
    return points.to(depth.dtype)


def project(points: Tensor,
            K: Tensor,
            T: Tensor,
            eps: float = 1e-7) -> Dict[str, Tensor]:
    """Transform points with ``T`` and project them with ``K``.

    Args:
        points (Tensor): (B, 4, M) homogeneous points.
        K (Tensor): (B, 4, 4) ``cam2img`` of the destination camera.
        T (Tensor): (B, 4, 4) maps ``points``' frame to the destination
            camera frame (e.g. ``T_src_from_tgt``).
        eps (float): Depth below which a point counts as behind the camera;
            its pixel is computed with depth clamped to ``eps``.
            Defaults to 1e-7.

    Returns:
        dict: ``pix`` (B, M, 2) pixel coordinates (u, v) and ``depth``
        (B, M) z in the destination camera (<= 0 behind it); dtype of
        ``points`` (computed in >= float32).
    """
    with no_autocast(points):
        p = at_least_fp32(points)
        cam = (K.to(p.dtype) @ T.to(p.dtype) @ p)[:, :3]
        z = cam[:, 2]
        pix = cam[:, :2] / z.clamp(min=eps).unsqueeze(1)
    return dict(
        pix=pix.transpose(1, 2).to(points.dtype), depth=z.to(points.dtype))


def pixels_to_grid(pix: Tensor, height: int, width: int) -> Tensor:
    """Pixel coordinates to ``grid_sample`` coordinates (align_corners=False).

    Args:
        pix (Tensor): (..., 2) pixel coordinates (u, v).
        height (int): Height H of the sampled image.
        width (int): Width W of the sampled image.

    Returns:
        Tensor: (..., 2) in [-1, 1] inside the image.
    """
    size = pix.new_tensor([width, height])
    return (pix + 0.5) / size * 2 - 1


def warp(src: Tensor,
         depth_tgt: Tensor,
         K_tgt: Tensor,
         K_src: Tensor,
         T_src_from_tgt: Tensor,
         padding_mode: str = 'border') -> Dict[str, Tensor]:
    """Inverse-warp a source image into the target view.

    Each target pixel is lifted with its depth, moved into the source camera
    and sampled bilinearly from ``src``.

    Args:
        src (Tensor): (B, C, H, W) source image or features.
        depth_tgt (Tensor): (B, 1, H, W) target depth in metres.
        K_tgt (Tensor): (B, 4, 4) target ``cam2img`` at resolution (H, W).
        K_src (Tensor): (B, 4, 4) source ``cam2img`` at resolution (H, W).
        T_src_from_tgt (Tensor): (B, 4, 4) target camera frame -> source
            camera frame.
        padding_mode (str): ``grid_sample`` padding. Defaults to 'border'.

    Returns:
        dict: ``img`` (B, C, H, W) the source seen from the target and
        ``valid`` (B, 1, H, W) bool, True where the point is in front of the
        source camera and inside its image.
    """
    out = warp_sources(src[:, None], depth_tgt, K_tgt, K_src[:, None],
                       T_src_from_tgt[:, None], padding_mode)
    return dict(img=out['img'][:, 0], valid=out['valid'][:, 0])


def warp_sources(src: Tensor,
                 depth_tgt: Tensor,
                 K_tgt: Tensor,
                 K_src: Tensor,
                 T_src_from_tgt: Tensor,
                 padding_mode: str = 'border',
                 eps: float = 1e-7) -> Dict[str, Tensor]:
    """Inverse-warp S source images into one target view each.

    :func:`warp` for several sources of the same target: the target's
    pixels are lifted once and projected into all S sources with one
    matrix product, instead of lifting a copy of the depth per source.

    Args:
        src (Tensor): (B, S, C, H, W) source images or features.
        depth_tgt (Tensor): (B, 1, H, W) target depth in metres.
        K_tgt (Tensor): (B, 4, 4) target ``cam2img`` at resolution (H, W).
        K_src (Tensor): (B, S, 4, 4) source ``cam2img`` at (H, W).
        T_src_from_tgt (Tensor): (B, S, 4, 4) target camera frame -> source
            camera frame.
        padding_mode (str): ``grid_sample`` padding. Defaults to 'border'.
        eps (float): Depth below which a point counts as behind the source
            camera (:func:`project`). Defaults to 1e-7.

    Returns:
        dict: ``img`` (B, S, C, H, W) each source seen from the target and
        ``valid`` (B, S, 1, H, W) bool, True where the point is in front of
        that source camera and inside its image.
    """
    b, s, c = src.shape[:3]
    _, _, h, w = depth_tgt.shape
    points = backproject(at_least_fp32(depth_tgt), inverse(K_tgt))
    with no_autocast(points):
        # rows of G K_src T for all sources at once, (B, S * 3, 4) @ (B, 4,
        # M), where G maps pixels to grid_sample's coordinates
        # (pixels_to_grid, folded into the projection: u -> (2 u + 1) / W
        # - 1 is affine), so that x / z and y / z are the grid itself
        proj = (K_src.to(points.dtype) @ T_src_from_tgt.to(points.dtype))
        to_grid = points.new_tensor([[2 / w, 0, 1 / w - 1],
                                     [0, 2 / h, 1 / h - 1], [0, 0, 1]])
        cam = (to_grid @ proj[:, :, :3]).reshape(b, s * 3, 4) @ points
        # split, not indexed: the backward concatenates the two parts'
        # gradients instead of zero-filling a full-size one for each
        xy, z = cam.view(b, s, 3, h * w).split([2, 1], dim=2)
        # one reciprocal and products: a division's backward is two more
        # divisions over every point
        grid = xy * z.clamp(min=eps).reciprocal()
        valid = (grid.abs() <= 1).all(dim=2) & (z.squeeze(2) > 0)
        grid = grid.transpose(2, 3)
    src32 = at_least_fp32(src)
    with no_autocast(src):
        img = F.grid_sample(
            src32.flatten(0, 1),
            grid.reshape(b * s, h, w, 2).to(src32.dtype),
            mode='bilinear',
            padding_mode=padding_mode,
            align_corners=False)
    return dict(
        img=img.view(b, s, c, h, w).to(src.dtype),
        valid=valid.view(b, s, 1, h, w))


def skew(vec: Tensor) -> Tensor:
    """Cross-product matrices: ``skew(a) @ b == a x b``.

    Args:
        vec (Tensor): (..., 3).

    Returns:
        Tensor: (..., 3, 3).
    """
    x, y, z = vec.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero],
                       dim=-1).reshape(vec.shape + (3, ))


def axis_angle_to_matrix(axisangle: Tensor, eps: float = 1e-6) -> Tensor:
    """Rodrigues' formula: rotation vector to rotation matrix.

    ``R = I + a(theta) [r]x + b(theta) [r]x^2`` with ``a = sin(t) / t`` and
    ``b = (1 - cos(t)) / t^2``; Taylor series below ``theta^2 < eps`` keep
    the value and the gradient finite at zero rotation.

    Args:
        axisangle (Tensor): (..., 3) axis times angle (radians).
        eps (float): Squared angle below which the series is used.
            Defaults to 1e-6.

    Returns:
        Tensor: (..., 3, 3) rotation matrices.
    """
    theta2 = (axisangle * axisangle).sum(-1, keepdim=True).unsqueeze(-1)
    small = theta2 < eps
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = safe2.sqrt()
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / safe2)
    k = skew(axisangle)
    eye = torch.eye(3, dtype=axisangle.dtype, device=axisangle.device)
    return eye + a * k + b * (k @ k)


def matrix_to_axis_angle(rot: Tensor, eps: float = 1e-6) -> Tensor:
    """Logarithm of rotation matrices, angle in [0, pi].

    With ``v = vee(R - R^T) / 2 = sin(t) axis`` and ``c = (tr R - 1) / 2``,
    ``t = atan2(|v|, c)`` and the vector is ``v t / |v|`` (series for small
    ``|v|``). Near ``t = pi`` ``v`` vanishes, so for ``c < 0`` the axis is
    read from the symmetric part ``(R + R^T) / 2 - c I = (1 - c) a a^T``
    instead, signed like ``v``.

    Args:
        rot (Tensor): (..., 3, 3) rotation matrices.
        eps (float): ``|v|^2`` below which the series is used.
            Defaults to 1e-6.

    Returns:
        Tensor: (..., 3) axis-angle vectors.
    """
    vee = torch.stack([
        rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0],
        rot[..., 1, 0] - rot[..., 0, 1]
    ], -1) / 2
    cos = ((rot.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    sin2 = (vee * vee).sum(-1)
    small = sin2 < eps
    # |v| with a finite gradient at v = 0, accurate to ~1e-19 in float32.
    theta = torch.atan2((sin2 + torch.finfo(rot.dtype).tiny).sqrt(), cos)
    sin = torch.where(small, torch.ones_like(sin2), sin2).sqrt()
    factor = torch.where(small, 1 + sin2 / 6, theta / sin)
    acute = vee * factor.unsqueeze(-1)
    # Obtuse angles: axis from the symmetric part, sign from vee.
    obtuse_mask = cos < 0
    eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
    denom = torch.where(obtuse_mask, 1 - cos, torch.ones_like(cos))
    outer = ((rot + rot.transpose(-1, -2)) / 2 -
             cos[..., None, None] * eye) / denom[..., None, None]
    k = outer.diagonal(dim1=-2, dim2=-1).argmax(-1, keepdim=True)
    col = outer.gather(-1, k.unsqueeze(-1).expand(outer.shape[:-1] + (1, )))
    col = col.squeeze(-1)
    axis = col / col.gather(-1, k).clamp(min=1e-12).sqrt()
    flip = ((axis * vee).sum(-1, keepdim=True) < 0).to(rot.dtype)
    obtuse = axis * (1 - 2 * flip) * theta.unsqueeze(-1)
    return torch.where(obtuse_mask.unsqueeze(-1), obtuse, acute)


def pose_vec_to_mat(axisangle: Tensor,
                    translation: Tensor,
                    invert: bool = False) -> Tensor:
    """Axis-angle and translation to a 4x4 rigid transform.

    Args:
        axisangle (Tensor): (..., 3) rotation vector.
        translation (Tensor): (..., 3) translation.
        invert (bool): Return the inverse ``[R^T, -R^T t]`` instead of
            ``[R, t]`` (e.g. for the motion of the reversed frame pair).
            Defaults to False.

    Returns:
        Tensor: (..., 4, 4) homogeneous transform, at least float32 (a
        network's bfloat16 output is promoted; the matrix feeds warps).
    """
    with no_autocast(axisangle):
        rot = axis_angle_to_matrix(at_least_fp32(axisangle))
        t = at_least_fp32(translation).unsqueeze(-1)
        if invert:
            rot = rot.transpose(-1, -2)
            t = -rot @ t
        top = torch.cat([rot, t], dim=-1)
        bottom = torch.zeros_like(top[..., :1, :])
        bottom[..., 0, 3] = 1
        return torch.cat([top, bottom], dim=-2)


def mat_to_pose_vec(T: Tensor) -> PoseVec:
    """4x4 rigid transform to axis-angle and translation.

    Args:
        T (Tensor): (..., 4, 4) rigid transforms.

    Returns:
        PoseVec: ``axisangle`` (..., 3) and ``translation`` (..., 3).
    """
    return PoseVec(matrix_to_axis_angle(T[..., :3, :3]), T[..., :3, 3])


def conjugate(P: Tensor, E: Tensor) -> Tensor:
    """Change the frame of a motion: ``E @ P @ E^-1``.

    With ``P`` a camera's motion ``T_src_from_tgt`` in its own frame and
    ``E = cam2ego``, the result is the ego's motion in the ego frame.

    Args:
        P (Tensor): (..., 4, 4) motion expressed in frame a.
        E (Tensor): (..., 4, 4) a -> b transform.

    Returns:
        Tensor: (..., 4, 4) the motion expressed in frame b.
    """
    return E @ P @ inverse(E)


__all__ = [
    'PoseVec', 'ScaledDepth', 'at_least_fp32', 'axis_angle_to_matrix',
    'backproject', 'conjugate', 'depth_to_disp', 'disp_to_depth', 'inverse',
    'mat_to_pose_vec', 'matrix_to_axis_angle', 'no_autocast', 'pixel_grid',
    'pixels_to_grid', 'pose_vec_to_mat', 'project', 'skew', 'warp',
    'warp_sources'
]
