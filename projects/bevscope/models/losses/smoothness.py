"""Edge-aware disparity smoothness (Monodepth2)."""
from typing import Dict, Tuple, Union

import torch
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..geometry import at_least_fp32, no_autocast


def edge_aware_gradients(disp: Tensor, img: Tensor) -> Dict[str, Tensor]:
    """Disparity gradients damped where the image has edges.

    ``|d_x disp*| * exp(-mean_c |d_x img|)`` and the same along y, with
    ``disp* = disp / mean(disp)`` per image, so the loss does not favour
    shrinking the disparity.

    Args:
        disp (Tensor): (..., 1, h, w) disparity.
        img (Tensor): (..., C, h, w) image at the same resolution.

    Returns:
        dict: ``x`` (..., 1, h, w - 1) and ``y`` (..., 1, h - 1, w).
    """
    disp = disp / (disp.mean(dim=(-2, -1), keepdim=True) + 1e-7)
    grad_disp_x = (disp[..., :, :-1] - disp[..., :, 1:]).abs()
    grad_disp_y = (disp[..., :-1, :] - disp[..., 1:, :]).abs()
    grad_img_x = (img[..., :, :-1] - img[..., :, 1:]).abs().mean(
        -3, keepdim=True)
    grad_img_y = (img[..., :-1, :] - img[..., 1:, :]).abs().mean(
        -3, keepdim=True)
    return dict(
        x=grad_disp_x * torch.exp(-grad_img_x),
        y=grad_disp_y * torch.exp(-grad_img_y))


@MODELS.register_module()
class SmoothnessLoss(nn.Module):
    """Edge-aware smoothness of mean-normalised disparity.

    Args:
        loss_weight (float): Multiplies the loss (paper: 1e-3).
            Defaults to 1e-3.
    """

    def __init__(self, loss_weight: float = 1e-3) -> None:
        super().__init__()
        self.loss_weight = loss_weight

    def forward(
        self,
        disp: Tensor,
        img: Tensor,
        return_map: bool = False
    ) -> Union[Tensor, Tuple[Tensor, Dict[str, Tensor]]]:
        """Compute the loss (the caller divides by ``2 ** scale`` if needed).

        Args:
            disp (Tensor): (B, 1, h, w) disparity; any leading dims, e.g.
                (B, N, 1, h, w), work too.
            img (Tensor): (B, 3, h, w) image at the disparity's resolution.
            return_map (bool): Also return the gradient maps ``x``
                (B, 1, h, w - 1) and ``y`` (B, 1, h - 1, w).
                Defaults to False.

        Returns:
            Tensor | tuple: Scalar loss times ``loss_weight`` [, maps].
        """
        if disp.shape[-3] != 1 or disp.shape[-2:] != img.shape[-2:]:
            raise ValueError(
                f'SmoothnessLoss: disp must be (B, 1, h, w) and img '
                f'(B, 3, h, w) of the same size, got {tuple(disp.shape)} '
                f'and {tuple(img.shape)}')
        with no_autocast(disp):
            maps = edge_aware_gradients(
                at_least_fp32(disp), at_least_fp32(img))
            loss = self.loss_weight * (maps['x'].mean() + maps['y'].mean())
        return (loss, maps) if return_map else loss
