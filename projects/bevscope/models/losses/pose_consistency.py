"""Camera pose consistency (paper Eq. 8, read as in FSM)."""
from typing import Dict, Tuple, Union

from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..geometry import at_least_fp32, conjugate, mat_to_pose_vec, no_autocast


@MODELS.register_module()
class PoseConsistencyLoss(nn.Module):
    """The ego motions implied by the cameras must agree.

    Eq. 8 read literally, ``||P_i^ego||_1``, would pull the ego motion to
    zero; as in FSM the cameras are made to agree instead:
    ``mean_i |t_i - mean_j t_j|_1 + |r_i - mean_j r_j|_1`` with ``r`` the
    axis-angle and ``t`` the translation of ``P_i^ego`` (metres, radians),
    averaged over the batch.

    Args:
        loss_weight (float): Multiplies the loss (paper: 1e-4).
            Defaults to 1e-4.
    """

    def __init__(self, loss_weight: float = 1e-4) -> None:
        super().__init__()
        self.loss_weight = loss_weight

    def forward(
        self,
        cam_motion: Tensor,
        cam2ego: Tensor,
        return_map: bool = False
    ) -> Union[Tensor, Tuple[Tensor, Dict[str, Tensor]]]:
        """Compute the loss.

        Args:
            cam_motion (Tensor): (B, N, 4, 4) each camera's predicted
                ``T_src_from_tgt`` in its own frame.
            cam2ego (Tensor): (B, N, 4, 4) camera -> ego.
            return_map (bool): Also return ``ego_motion`` (B, N, 4, 4) and
                the per-camera ``error`` (B, N). Defaults to False.

        Returns:
            Tensor | tuple: Scalar loss times ``loss_weight`` [, maps].
        """
        if cam_motion.dim() != 4 or cam_motion.shape[-2:] != (4, 4) or \
                cam2ego.shape != cam_motion.shape:
            raise ValueError(
                f'PoseConsistencyLoss: cam_motion and cam2ego must both be '
                f'(B, N, 4, 4), got {tuple(cam_motion.shape)} and '
                f'{tuple(cam2ego.shape)}')
        with no_autocast(cam_motion):
            ego = conjugate(at_least_fp32(cam_motion), at_least_fp32(cam2ego))
            rot, trans = mat_to_pose_vec(ego)
            error = ((trans - trans.mean(1, keepdim=True)).abs().sum(-1) +
                     (rot - rot.mean(1, keepdim=True)).abs().sum(-1))
            loss = self.loss_weight * error.mean()
        if return_map:
            return loss, dict(ego_motion=ego, error=error)
        return loss
