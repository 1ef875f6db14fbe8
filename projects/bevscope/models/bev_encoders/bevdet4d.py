"""BEVDet4D: BEVDet on the current and the history frame, fused in BEV."""
from typing import Dict, List, Optional, Tuple

import torch
from mmdet3d.registry import MODELS
from torch import Tensor

from .bev_grid import align_prev_bev
from .lss import BEVDetEncoder


@MODELS.register_module()
class BEVDet4DEncoder(BEVDetEncoder):
    """BEVDet4D's BEV encoder (BEVDet4D, Huang & Huang 2022), on mmengine.

    The LSS view transform pools the current frame into a BEV map; the
    history frame's pooled map (its ``state``, built by the model from the
    history images) is resampled into the current LiDAR frame by the known
    ego motion (:func:`.bev_grid.align_prev_bev`), concatenated on the
    channels, and the BEV backbone and neck encode both. Without a history
    (a scene start) the current map stands in for it, as BEVDet4D repeats
    the current frame. The settings are BEVDet's (see
    :class:`BEVDetEncoder`); the BEV backbone reads
    ``2 * context_channels``. BEVDet4D's small BEV pre-encoder before the
    concatenation is left out.

    Contract: ``uses_history`` is True; ``state`` is the current pooled map
    (B, context_channels, Hb, Wb), in this frame's LiDAR frame, detached
    from the graph.

    Args: as :class:`BEVDetEncoder`.
    """
    USES_HISTORY = True

    def _bev_in_channels(self) -> int:
        """Current and history pooled maps, concatenated."""
        return 2 * self.context_channels

    def forward(self,
                mlvl_feats: List[Tensor],
                lidar2img: Tensor,
                img_shape: Tuple[int, int],
                history: Optional[Tensor] = None,
                curr2prev: Optional[Tensor] = None) -> Dict[str, Tensor]:
        """Build the BEV feature (see :meth:`BaseBEVEncoder.forward`).

        Returns:
            dict[str, Tensor]: ``bev`` (B, out_channels, Hb, Wb), ``state``
            (B, context_channels, Hb, Wb) and ``depth`` (B, N, D, Hf, Wf).
        """
        self.check_inputs(mlvl_feats, lidar2img, history, curr2prev)
        lifted = self.view_transform(mlvl_feats[0], lidar2img, img_shape)
        current = lifted['bev']
        if history is None:
            previous = current.detach()
        else:
            previous = align_prev_bev(history, curr2prev, self.pc_range)['bev']
        bev = self.encode(torch.cat([current, previous], 1))
        return dict(bev=bev, state=current.detach(), depth=lifted['depth'])
