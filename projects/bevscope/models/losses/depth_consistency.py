"""Multi-camera depth consistency (MCDP) on overlapping views."""
from typing import Dict, List, Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..geometry import (at_least_fp32, backproject, inverse, no_autocast,
                        pixels_to_grid, project)
from .utils import masked_mean

Pairs = Sequence[Tuple[int, int]]


def ring_pairs(cam2ego: Tensor) -> List[Tuple[int, int]]:
    """Neighbouring cameras of a surround rig, from the extrinsics.

    Cameras are sorted by the yaw of their optical axis in the ego frame;
    consecutive ones (and the last and the first) are neighbours. For
    nuScenes this is FRONT - FRONT_RIGHT - BACK_RIGHT - BACK - BACK_LEFT -
    FRONT_LEFT - FRONT, whatever the camera order.

    Args:
        cam2ego (Tensor): (N, 4, 4) camera -> ego of one sample.

    Returns:
        list[tuple[int, int]]: Unordered pairs ``(i, j)``, ``i < j``.
    """
    n = cam2ego.shape[0]
    axis = cam2ego[:, :3, 2].detach().float()
    order = torch.atan2(axis[:, 1], axis[:, 0]).argsort().tolist()
    pairs = {
        tuple(sorted((order[k], order[(k + 1) % n])))
        for k in range(n) if n > 1
    }
    return sorted(pairs)


def transfer_depth(depth_i: Tensor, K_i: Tensor, K_j: Tensor,
                   T_j_from_i: Tensor) -> Dict[str, Tensor]:
    """Move camera i's depth into camera j's view.

    Args:
        depth_i (Tensor): (B, 1, H, W) depth of camera i.
        K_i (Tensor): (B, 4, 4) ``cam2img`` of camera i at (H, W).
        K_j (Tensor): (B, 4, 4) ``cam2img`` of camera j at (H, W).
        T_j_from_i (Tensor): (B, 4, 4) camera i frame -> camera j frame.

    Returns:
        dict: For each pixel of camera i, ``pix`` (B, H * W, 2) where its
        point lands in camera j and ``depth`` (B, H * W) its depth there.
    """
    return project(backproject(depth_i, inverse(K_i)), K_j, T_j_from_i)


def _extremum3x3(x: Tensor, op, pad: float) -> Tensor:
    """Max (``op=torch.maximum``, ``pad=-inf``) or min of the 3x3
    neighbourhood of every pixel, rows of three then three rows; what
    ``max_pool2d(x, 3, stride=1, padding=1)`` gives, several times faster
    on the CPU.

    Args:
        x (Tensor): (..., H, W).
        op (callable): ``torch.maximum`` or ``torch.minimum``.
        pad (float): The neutral value of ``op`` outside the image.

    Returns:
        Tensor: (..., H, W).
    """
    p = F.pad(x, (1, 1, 1, 1), value=pad)
    rows = op(op(p[..., :-2, :], p[..., 1:-1, :]), p[..., 2:, :])
    return op(op(rows[..., :-2], rows[..., 1:-1]), rows[..., 2:])


@MODELS.register_module()
class DepthConsistencyLoss(nn.Module):
    """Depths of overlapping cameras must agree (MCDP), both directions.

    For each pair (i, j) and each pixel of camera i: back-project with
    ``D_i``, move the point into camera j with each camera's own pose
    (``ego2global @ cam2ego``, as the spatial warp does; the extrinsics
    alone without ``ego2global``) and compare its depth ``z`` there with
    ``D_j`` sampled bilinearly at its pixel, by the scale-invariant
    relative difference ``|z - D_j| / (z + D_j)`` (in [0, 1)). An absolute
    difference in metres would reward shrinking the scene: it falls with
    the depths' scale. Counted where the point lands in front of camera j
    and inside its image, and left out:

    - near the depth cap (``D_i``, ``z`` or ``D_j`` at or above
      ``cap_ratio`` of ``max_depth``): sky and far background, where a
      capped depth says nothing;
    - occluded: the point of camera i lies clearly behind what camera j
      sees (``z > (1 + occlusion) * D_j``), so j sees something else
      there. The opposite case (``D_j`` too far) is counted, and a depth
      of j that is too near is caught by the direction j -> i;
    - depth edges of camera j (a depth ratio above ``1 + occlusion``
      within the 3x3 pixels around the sampled one), where the bilinear
      sample blends two surfaces.

    The mean over all counted pixels of all directed pairs; no
    ground-truth rescaling.

    Args:
        loss_weight (float): Multiplies the loss (paper: 1e-4).
            Defaults to 1e-4.
        pairs (list[tuple[int, int]], optional): Unordered camera index
            pairs; both directions are used. Defaults to None: the ring
            neighbours from the extrinsics (:func:`ring_pairs`).
        cap_ratio (float): Fraction of ``max_depth`` from which a depth
            counts as capped, in (0, 1]. Defaults to 0.9.
        occlusion (float): Relative margin by which ``z`` must exceed
            ``D_j`` to count as occluded, > 0. Defaults to 0.1.
    """

    def __init__(self,
                 loss_weight: float = 1e-4,
                 pairs: Optional[Pairs] = None,
                 cap_ratio: float = 0.9,
                 occlusion: float = 0.1) -> None:
        super().__init__()
        if not 0 < cap_ratio <= 1:
            raise ValueError(f'DepthConsistencyLoss: cap_ratio must lie in '
                             f'(0, 1], got {cap_ratio}')
        if occlusion <= 0:
            raise ValueError(f'DepthConsistencyLoss: occlusion must be > 0, '
                             f'got {occlusion}')
        self.loss_weight = loss_weight
        self.pairs = None if pairs is None else [tuple(p) for p in pairs]
        self.cap_ratio = cap_ratio
        self.occlusion = occlusion

    def _depth_edges(self, depth: Tensor) -> Tensor:
        """Where bilinear sampling of ``depth`` would blend two surfaces.

        Args:
            depth (Tensor): (..., H, W) depth.

        Returns:
            Tensor: (..., H, W) float, 1 where the pixel's 3x3
            neighbourhood (inside the image) spans a depth ratio above
            ``1 + occlusion``, else 0.
        """
        high = _extremum3x3(depth, torch.maximum, float('-inf'))
        low = _extremum3x3(depth, torch.minimum, float('inf'))
        return (high > (1 + self.occlusion) * low).to(depth.dtype)

    def forward(
        self,
        depth: Tensor,
        cam2img: Tensor,
        cam2ego: Tensor,
        ego2global: Optional[Tensor] = None,
        max_depth: Optional[Union[float, Tensor]] = None,
        pairs: Optional[Pairs] = None,
        return_map: bool = False
    ) -> Union[Tensor, Tuple[Tensor, Dict[str, Union[Tensor, List]]]]:
        """Compute the loss.

        Args:
            depth (Tensor): (B, N, 1, H, W) predicted depth, metres.
            cam2img (Tensor): (B, N, 4, 4) intrinsics at resolution (H, W).
            cam2ego (Tensor): (B, N, 4, 4) camera -> ego.
            ego2global (Tensor, optional): (B, N, 4, 4) each camera's ego
                pose at its own timestamp. Defaults to None (one ego pose
                for all cameras: the extrinsics alone).
            max_depth (float | Tensor, optional): The depth cap, a float or
                (B, N) per camera (focal-normalised depth caps each camera
                at its own metric depth). Defaults to None (no cap).
            pairs (list[tuple[int, int]], optional): Overrides the pairs of
                the constructor. Defaults to None.
            return_map (bool): Also return ``error``, ``valid`` and
                ``occluded`` (B, P, 1, H, W) in camera i's pixels and the
                directed ``pairs`` (i, j) they belong to. Defaults to False.

        Returns:
            Tensor | tuple: Scalar loss times ``loss_weight`` [, maps].
        """
        b, n, _, h, w = depth.shape
        shapes = dict(cam2img=cam2img, cam2ego=cam2ego, ego2global=ego2global)
        bad = {
            k: tuple(v.shape)
            for k, v in shapes.items()
            if v is not None and v.shape != (b, n, 4, 4)
        }
        if bad:
            raise ValueError(f'DepthConsistencyLoss: cam2img, cam2ego and '
                             f'ego2global must be ({b}, {n}, 4, 4) like '
                             f'depth {tuple(depth.shape)}, got {bad}')
        pairs = pairs if pairs is not None else self.pairs
        if pairs is None:
            pairs = ring_pairs(cam2ego[0])
        for i, j in pairs:
            if not (0 <= i < n and 0 <= j < n and i != j):
                raise ValueError(f'DepthConsistencyLoss: bad camera pair '
                                 f'({i}, {j}) for {n} cameras')
        directed = [(i, j) for p in pairs for i, j in (p, p[::-1])]
        src = torch.tensor([i for i, _ in directed],
                           dtype=torch.long,
                           device=depth.device)
        dst = torch.tensor([j for _, j in directed],
                           dtype=torch.long,
                           device=depth.device)
        k = len(directed)
        with no_autocast(depth):
            depth32 = at_least_fp32(depth)
            K, E = at_least_fp32(cam2img), at_least_fp32(cam2ego)
            if ego2global is not None:
                E = at_least_fp32(ego2global) @ E
            depth_i = depth32[:, src].reshape(b * k, 1, h, w)
            depth_j = depth32[:, dst].reshape(b * k, 1, h, w)
            T_j_from_i = inverse(E[:, dst]) @ E[:, src]
            moved = transfer_depth(depth_i, K[:, src].reshape(-1, 4, 4),
                                   K[:, dst].reshape(-1, 4, 4),
                                   T_j_from_i.reshape(-1, 4, 4))
            grid = pixels_to_grid(moved['pix'], h, w).reshape(b * k, h, w, 2)
            sampled = F.grid_sample(
                depth_j, grid, padding_mode='border', align_corners=False)
            z = moved['depth'].reshape(b * k, 1, h, w)
            inside = (grid.abs() <= 1).all(-1).unsqueeze(1)
            valid = inside & (z > 0) & (sampled > 0) & (depth_i > 0)
            if max_depth is not None:
                cap = self.cap_ratio * torch.as_tensor(
                    max_depth, dtype=depth32.dtype,
                    device=depth.device).expand(b, n)
                cap_i = cap[:, src].reshape(b * k, 1, 1, 1)
                cap_j = cap[:, dst].reshape(b * k, 1, 1, 1)
                valid &= (depth_i < cap_i) & (z < cap_j) & (sampled < cap_j)
            # each camera's edges once, sampled at the nearest pixel
            edges = self._depth_edges(depth32.detach())[:, dst]
            valid &= ~(
                F.grid_sample(
                    edges.reshape(b * k, 1, h, w),
                    grid,
                    mode='nearest',
                    align_corners=False) > 0)
            occluded = valid & (z > (1 + self.occlusion) * sampled)
            valid &= ~occluded
            # z + sampled > 0 where valid; elsewhere the value is masked
            error = (z - sampled).abs() / (z + sampled).clamp(min=1e-6)
            loss = self.loss_weight * masked_mean(error, valid)
        if not return_map:
            return loss
        return loss, dict(
            error=torch.where(valid, error,
                              torch.zeros_like(error)).reshape(b, k, 1, h, w),
            valid=valid.reshape(b, k, 1, h, w),
            occluded=occluded.reshape(b, k, 1, h, w),
            pairs=directed)
