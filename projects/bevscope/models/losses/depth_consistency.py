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


@MODELS.register_module()
class DepthConsistencyLoss(nn.Module):
    """Depths of overlapping cameras must agree (MCDP), both directions.

    For each pair (i, j) and each pixel of camera i: back-project with
    ``D_i``, move the point into camera j with the extrinsics, and compare
    its depth there with ``D_j`` sampled bilinearly at its pixel, where the
    point is in front of camera j, inside its image and both depths are
    positive: ``mean |D_i->j - D_j|`` in metres over all such pixels of all
    directed pairs. No ground-truth rescaling. Occlusions between the two
    views are not modelled.

    Args:
        loss_weight (float): Multiplies the loss (paper: 1e-4).
            Defaults to 1e-4.
        pairs (list[tuple[int, int]], optional): Unordered camera index
            pairs; both directions are used. Defaults to None: the ring
            neighbours from the extrinsics (:func:`ring_pairs`).
    """

    def __init__(self,
                 loss_weight: float = 1e-4,
                 pairs: Optional[Pairs] = None) -> None:
        super().__init__()
        self.loss_weight = loss_weight
        self.pairs = None if pairs is None else [tuple(p) for p in pairs]

    def forward(
        self,
        depth: Tensor,
        cam2img: Tensor,
        cam2ego: Tensor,
        pairs: Optional[Pairs] = None,
        return_map: bool = False
    ) -> Union[Tensor, Tuple[Tensor, Dict[str, Union[Tensor, List]]]]:
        """Compute the loss.

        Args:
            depth (Tensor): (B, N, 1, H, W) predicted depth, metres.
            cam2img (Tensor): (B, N, 4, 4) intrinsics at resolution (H, W).
            cam2ego (Tensor): (B, N, 4, 4) camera -> ego, same timestamp
                for all cameras.
            pairs (list[tuple[int, int]], optional): Overrides the pairs of
                the constructor. Defaults to None.
            return_map (bool): Also return ``error`` and ``valid``
                (B, P, 1, H, W) in camera i's pixels and the directed
                ``pairs`` (i, j) they belong to. Defaults to False.

        Returns:
            Tensor | tuple: Scalar loss times ``loss_weight`` [, maps].
        """
        b, n, _, h, w = depth.shape
        if cam2img.shape != (b, n, 4, 4) or cam2ego.shape != (b, n, 4, 4):
            raise ValueError(
                f'DepthConsistencyLoss: cam2img and cam2ego must be '
                f'({b}, {n}, 4, 4) like depth {tuple(depth.shape)}, got '
                f'{tuple(cam2img.shape)} and {tuple(cam2ego.shape)}')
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
            error = (z - sampled).abs()
            loss = self.loss_weight * masked_mean(error, valid)
        if not return_map:
            return loss
        return loss, dict(
            error=torch.where(valid, error,
                              torch.zeros_like(error)).reshape(b, k, 1, h, w),
            valid=valid.reshape(b, k, 1, h, w),
            pairs=directed)
