"""The SSIM variants the loss benchmark compares, and their precision.

``kernel`` (the compiled CPU kernel's SSIM, inside the photometric error),
``bevscope`` (:class:`~..models.losses.SSIM`), ``one-pass`` and
``five-pass`` (the textbook ``E[x^2] - E[x]^2`` form, autograd; what
shipped before).
"""
from typing import Dict, Optional, Tuple, Type

import torch
import torch.nn.functional as F
from torch import Tensor

from ..models import losses
from ..ops import cpu_ops


class OnePassSSIM(losses.SSIM):
    """Raw-moment SSIM, the five means from one pooling (autograd)."""

    def local_means(self, x: Tensor, y: Tensor) -> Tuple[Tensor, ...]:
        """mu_x, mu_y, E[x^2], E[y^2], E[xy], each (M, C, H, W)."""
        x = F.pad(x, (1, 1, 1, 1), mode='reflect')
        y = F.pad(y, (1, 1, 1, 1), mode='reflect')
        stacked = torch.cat([x, y, x * x, y * y, x * y], dim=1)
        mu_x, mu_y, e_xx, e_yy, e_xy = F.avg_pool2d(
            stacked, 3, stride=1).chunk(
                5, dim=1)
        return mu_x.clone(), mu_y.clone(), e_xx, e_yy, e_xy

    def forward(self,
                x: Tensor,
                y: Tensor,
                y_stats: Optional[Dict[str, Tensor]] = None) -> Tensor:
        """SSIM map of the broadcast shape of x and y (``y_stats``, the
        shipped SSIM's precomputed target statistics, are not used)."""
        x, y = torch.broadcast_tensors(x, y)
        c, h, w = x.shape[-3:]
        mu_x, mu_y, e_xx, e_yy, e_xy = self.local_means(
            x.reshape(-1, c, h, w), y.reshape(-1, c, h, w))
        mu_xy = mu_x * mu_y
        mu_sq = mu_x * mu_x + mu_y * mu_y
        num = (2 * mu_xy + self.c1) * (2 * (e_xy - mu_xy) + self.c2)
        den = (mu_sq + self.c1) * (e_xx + e_yy - mu_sq + self.c2)
        return (num / den).reshape(x.shape)


class FivePassSSIM(OnePassSSIM):
    """The same raw-moment SSIM with a separate pooling per local mean."""

    def local_means(self, x: Tensor, y: Tensor) -> Tuple[Tensor, ...]:
        """mu_x, mu_y, E[x^2], E[y^2], E[xy] from five poolings."""
        x = F.pad(x, (1, 1, 1, 1), mode='reflect')
        y = F.pad(y, (1, 1, 1, 1), mode='reflect')
        return tuple(
            F.avg_pool2d(t, 3, stride=1) for t in (x, y, x * x, y * y, x * y))


def ssim_variants() -> Dict[str, Optional[Type[losses.SSIM]]]:
    """The SSIM of each variant, by name; ``kernel``'s (None) is inside the
    compiled kernel, left out where it cannot be built."""
    kernel = {'kernel': None} if cpu_ops() is not None else {}
    return dict(
        kernel, **{
            'bevscope': losses.SSIM,
            'one-pass': OnePassSSIM,
            'five-pass': FivePassSSIM
        })


def build_loss(loss_name: str, ssim_name: str) -> losses.PhotometricLoss:
    """The loss to measure, with the SSIM variant swapped in.

    Args:
        loss_name (str): ``adaptive`` (:class:`AdaptivePhotometricLoss`)
            or any other (:class:`PhotometricLoss`).
        ssim_name (str): A key of :func:`ssim_variants`.
    """
    cls = (
        losses.AdaptivePhotometricLoss
        if loss_name == 'adaptive' else losses.PhotometricLoss)
    loss = cls(cpu_kernel=ssim_name == 'kernel')
    ssim = ssim_variants()[ssim_name]
    if ssim is not None:
        loss.ssim = ssim()
    return loss


def ssim_errors() -> Dict[str, float]:
    """Largest |SSIM - float64 reference| of each variant in float32.

    On random sources near random targets and on bright, nearly flat ones
    (variances ~1e-4 at means ~0.9, where raw moments cancel); for
    ``kernel`` of the channel mean of SSIM, the only SSIM it returns.
    """
    g = torch.Generator().manual_seed(0)
    target = torch.rand(2, 1, 3, 31, 37, generator=g)
    flat = 0.9 + 0.02 * torch.rand(target.shape, generator=g)
    pairs = [(target + 0.3 * torch.rand(2, 3, 3, 31, 37, generator=g) - 0.15,
              target),
             (flat + 0.01 * torch.rand(2, 3, 3, 31, 37, generator=g), flat)]
    variants = ssim_variants()
    errors = dict.fromkeys(variants, 0.0)
    for x, y in pairs:
        truth = FivePassSSIM()(x.double(), y.double())
        for name, cls in variants.items():
            if cls is None:  # the kernel: SSIM's channel mean
                ssim = build_loss('plain', name).error(x, y[:, 0])['ssim']
                err = ssim.double() - truth.mean(2, keepdim=True)
            else:
                err = cls()(x, y).double() - truth
            errors[name] = max(errors[name], err.abs().max().item())
    return errors
