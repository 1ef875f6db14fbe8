"""Dispatch of the photometric error to the compiled CPU kernel.

``photometric_cpu.cpp`` computes Eq. 5's ``pe`` (SSIM, L1 and their
channel mean) and its gradient in one pass each; :func:`kernel_applies`
says when it can stand in for the PyTorch formulation of
:meth:`~projects.bevscope.models.losses.PhotometricLoss.error`, and
:func:`fused_photometric_error` runs it.
"""
from typing import Optional, Tuple

import torch
from torch import Tensor
from torch.autograd.function import FunctionCtx, once_differentiable

from . import cpu_ops


def kernel_applies(pred: Tensor, target: Tensor) -> bool:
    """Whether the CPU kernel computes the error of these inputs.

    Float32 CPU tensors, ``pred`` (B, S, C, H, W) with H, W >= 2, a target
    without gradient (the kernel returns the gradient of ``pred`` only),
    and a kernel that could be built.
    """
    return (pred.device.type == 'cpu' and target.device.type == 'cpu'
            and pred.dtype == target.dtype == torch.float32
            and not target.requires_grad and pred.dim() == 5
            and min(pred.shape[-2:]) >= 2 and cpu_ops() is not None)


class _FusedErrorFunction(torch.autograd.Function):
    """``PhotometricLoss.error`` by the compiled CPU kernel
    (``photometric_cpu.cpp``): one pass forward, one
    backward, the gradient of the warped images only."""

    @staticmethod
    def forward(ctx: FunctionCtx, pred: Tensor, target: Tensor, alpha: float,
                c1: float, c2: float) -> Tuple[Tensor, Tensor]:
        kernel = cpu_ops()
        need_grad = ctx.needs_input_grad[0]
        pred = pred.contiguous()
        target = target.unsqueeze(1).contiguous()
        out = kernel.photometric_forward(pred, target, alpha, c1, c2,
                                         need_grad)
        if need_grad:
            ctx.save_for_backward(pred, target, out[2])
            ctx.alpha = alpha
        ctx.mark_non_differentiable(out[1])
        return out[0], out[1]

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx, grad_pe: Tensor,
                 grad_ssim: Optional[Tensor]) -> Tuple[Optional[Tensor], ...]:
        pred, target, factors = ctx.saved_tensors
        grad = cpu_ops().photometric_backward(grad_pe, pred, target, factors,
                                              ctx.alpha)
        return grad, None, None, None, None


def fused_photometric_error(pred: Tensor, target: Tensor, alpha: float,
                            c1: float, c2: float) -> Tuple[Tensor, Tensor]:
    """Eq. 5's error by the CPU kernel (see :func:`kernel_applies`).

    Args:
        pred (Tensor): (B, S, C, H, W) warped images, float32, CPU.
        target (Tensor): (B, C, H, W) target image, without gradient.
        alpha (float): Weight of the SSIM term.
        c1 (float): SSIM's luminance stabiliser.
        c2 (float): SSIM's contrast-structure stabiliser.

    Returns:
        tuple[Tensor, Tensor]: ``pe`` (B, S, 1, H, W), differentiable in
        ``pred``, and ``ssim`` (B, S, 1, H, W), without gradient; both
        channel means.
    """
    return _FusedErrorFunction.apply(pred, target, alpha, c1, c2)
