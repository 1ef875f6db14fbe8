"""Spatial cross-attention of BEV queries to the surround-view images."""
from typing import Dict

import torch
from mmdet3d.utils import OptMultiConfig
from mmengine.model import BaseModule
from torch import Tensor

from .anchored_deformable_attention import AnchoredDeformableAttention


def select_camera_queries(ref: Tensor,
                          valid: Tensor,
                          packed: bool = False) -> Dict[str, Tensor]:
    """Gather, for every camera, the BEV queries whose pillar it sees.

    A query belongs to a camera when at least one of its pillar points
    projects into it. Two layouts of the (camera, query) pairs: padded, the
    queries of each camera first (in query order) in L = max hits over
    cameras slots, later slots padding (the layout of mmcv's CUDA kernel);
    or ``packed``, one list of the M pairs without padding (camera-major,
    then query order), for the PyTorch sampling.

    Args:
        ref (Tensor): (B, N, Q, D, 2) normalised pillar points per camera.
        valid (Tensor): (B, N, Q, D) bool, the point is seen by the camera.
        packed (bool): Give the packed layout. Defaults to False.

    Returns:
        dict[str, Tensor]: ``num_cams`` (B, Q), the number of cameras that
        see each query, and padded:

        - ``index``: (B, N * L) long query index of every slot.
        - ``mask``: (B, N * L) bool, the slot holds a real query.
        - ``ref``: (B * N, L, D, 2) pillar points of every slot.

        or packed:

        - ``packed_query``: (M, ) long index into the (B * Q) queries of
          each pair.
        - ``packed_cam``: (M, ) long index into the (B * N) cameras.
        - ``packed_ref``: (1, M, D, 2) pillar points of every pair.
    """
    batch, num_cams, num_query, depth, _ = ref.shape
    hits = valid.any(-1)
    if packed:
        b, n, q = hits.nonzero(as_tuple=True)  # row-major: camera-major
        return dict(
            num_cams=hits.sum(1),
            packed_query=b * num_query + q,
            packed_cam=b * num_cams + n,
            packed_ref=ref[b, n, q].unsqueeze(0))
    count = hits.sum(-1)
    length = max(int(count.max()), 1)
    order = torch.sort(
        (~hits).to(torch.uint8), dim=-1, stable=True).indices[..., :length]
    mask = torch.arange(length, device=ref.device) < count.unsqueeze(-1)
    slot_ref = torch.gather(
        ref, 2, order[..., None, None].expand(-1, -1, -1, depth, 2))
    return dict(
        index=order.reshape(batch, -1),
        mask=mask.reshape(batch, -1),
        ref=slot_ref.reshape(batch * num_cams, length, depth, 2),
        num_cams=hits.sum(1))


class SpatialCrossAttention(BaseModule):
    """BEV queries sample the images around their projected pillars.

    For every camera, the queries it sees (see
    :func:`select_camera_queries`) attend with
    :class:`AnchoredDeformableAttention` around the projections of their
    pillar points in all feature levels of that camera; cameras ride on the
    batch axis. Each query takes the mean over the cameras that see it;
    queries seen by none are left unchanged. It runs the layout that
    :func:`select_camera_queries` gave: padded (equal lists per camera, for
    mmcv's CUDA kernel) or packed (one list without the padding slots that
    the cameras seeing fewer queries would carry; the encoder packs off
    CUDA).

    Args:
        embed_dims (int): Channels C. Defaults to 256.
        num_heads (int): Attention heads. Defaults to 8.
        num_levels (int): Image feature levels. Defaults to 4.
        num_points (int): Sampling points per head and level, split evenly
            between the pillar heights. Defaults to 8.
        num_points_in_pillar (int): Pillar heights D. Defaults to 4.
        dropout (float): Dropout on the attention output. Defaults to 0.1.
        init_cfg (dict or list[dict], optional): Initialisation config.
            Defaults to None.
    """

    def __init__(self,
                 embed_dims: int = 256,
                 num_heads: int = 8,
                 num_levels: int = 4,
                 num_points: int = 8,
                 num_points_in_pillar: int = 4,
                 dropout: float = 0.1,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.attn = AnchoredDeformableAttention(
            embed_dims=embed_dims,
            num_heads=num_heads,
            num_levels=num_levels,
            num_points=num_points,
            num_anchors=num_points_in_pillar,
            dropout=dropout)

    def forward(self, query: Tensor, query_pos: Tensor, value: Tensor,
                spatial_shapes: Tensor, level_start_index: Tensor,
                cam_queries: Dict[str, Tensor]) -> Tensor:
        """Update the BEV queries from the image features.

        Args:
            query (Tensor): (B, Q, C) BEV queries.
            query_pos (Tensor): (B or 1, Q, C) position embedding.
            value (Tensor): (B * N, S, C) image features of every camera,
                levels flattened and concatenated.
            spatial_shapes (Tensor): (num_levels, 2) long ``(h, w)``.
            level_start_index (Tensor): (num_levels,) long offsets into S.
            cam_queries (dict[str, Tensor]): Output of
                :func:`select_camera_queries`.

        Returns:
            Tensor: (B, Q, C) ``query`` plus the camera-averaged attention.
        """
        batch, num_query, channels = query.shape
        if 'packed_query' in cam_queries:
            return self._forward_packed(query, query_pos, value,
                                        spatial_shapes, level_start_index,
                                        cam_queries)
        index = cam_queries['index'].unsqueeze(-1).expand(-1, -1, channels)
        slots = torch.gather(query + query_pos, 1, index)
        slot_ref = cam_queries['ref']
        out = self.attn(
            slots.view(*slot_ref.shape[:2], channels), value, slot_ref,
            spatial_shapes, level_start_index).view(batch, -1, channels)
        out = out * cam_queries['mask'].unsqueeze(-1).to(out.dtype)
        total = out.new_zeros(batch, num_query,
                              channels).scatter_add_(1, index, out)
        num_cams = cam_queries['num_cams'].clamp(min=1).unsqueeze(-1)
        return query + total / num_cams.to(total.dtype)

    def _forward_packed(self, query: Tensor, query_pos: Tensor, value: Tensor,
                        spatial_shapes: Tensor, level_start_index: Tensor,
                        cam_queries: Dict[str, Tensor]) -> Tensor:
        """:meth:`forward` on the list of (camera, query) pairs."""
        batch, num_query, channels = query.shape
        index = cam_queries['packed_query']
        slots = (query + query_pos).reshape(-1, channels).index_select(
            0, index).unsqueeze(0)
        out = self.attn(
            slots,
            value,
            cam_queries['packed_ref'],
            spatial_shapes,
            level_start_index,
            query_batch=cam_queries['packed_cam'])[0]
        total = out.new_zeros(batch * num_query,
                              channels).index_add_(0, index, out)
        num_cams = cam_queries['num_cams'].clamp(min=1).unsqueeze(-1)
        return query + total.view(batch, num_query, channels) / num_cams.to(
            total.dtype)
