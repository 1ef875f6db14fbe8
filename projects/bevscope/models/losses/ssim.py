"""Per-pixel SSIM with a hand-written backward (the ``SSIM`` of Eq. 5).

A 3x3 box window with reflection padding, as Monodepth2's ``SSIM`` layer,
with centred window statistics (exact to float32 where
``E[x^2] - E[x]^2`` is not) and an autograd function whose backward goes
through the window sums' adjoints. :class:`~projects.bevscope.models.
losses.PhotometricLoss` uses it for its PyTorch path; the CPU kernel
(``projects/bevscope/ops/photometric_cpu.cpp``) computes the same SSIM in
its own pass.
"""
from typing import Dict, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.autograd.function import FunctionCtx, once_differentiable

#: An input's window statistics, :meth:`SSIM.stats`.
Stats = Dict[str, Tensor]


def _pad_reflect(t: Tensor) -> Tensor:
    """Reflection-pad the last two dims of a (..., H, W) tensor by one."""
    lead, (h, w) = t.shape[:-2], t.shape[-2:]
    padded = F.pad(t.reshape(-1, h, w), (1, 1, 1, 1), mode='reflect')
    return padded.view(*lead, h + 2, w + 2)


def _window_sum(t: Tensor, dim: int) -> Tensor:
    """Sums of the windows of three along ``dim`` (size n -> n - 2)."""
    n = t.shape[dim] - 2
    out = t.narrow(dim, 0, n) + t.narrow(dim, 1, n)
    return out.add_(t.narrow(dim, 2, n))


def _window_diffs(t: Tensor, dim: int) -> Tuple[Tensor, Tensor, Tensor]:
    """``(b - a, c - b, c - a)`` of every window ``(a, b, c)`` along dim."""
    n = t.shape[dim] - 1
    step = t.narrow(dim, 1, n) - t.narrow(dim, 0, n)
    first, second = step.narrow(dim, 0, n - 1), step.narrow(dim, 1, n - 1)
    return first, second, first + second


def _pair_sum(dx: Tuple[Tensor, ...], dy: Tuple[Tensor, ...]) -> Tensor:
    """Sum over a window's three pairs of the products of differences.

    For windows of three, ``sum_k (x_k - mean x) (y_k - mean y)`` is this
    sum over 3: the centred co-moment without the cancellation of
    ``E[xy] - E[x] E[y]``.
    """
    out = dx[0] * dy[0]
    out.addcmul_(dx[1], dy[1])
    return out.addcmul_(dx[2], dy[2])


def _centred(row_pair: Tensor, sum_pair: Tensor) -> Tensor:
    """81 x a window's co-moment from :func:`_pair_sum` of its rows' own
    differences (3 x smaller) and of the differences between its rows."""
    return _window_sum(row_pair, -2).mul_(3).add_(sum_pair)


def _box_sum_adjoint(g: Tensor) -> Tensor:
    """Adjoint of ``t -> 3x3 window sums of reflect_pad(t)``.

    Args:
        g (Tensor): (..., H, W) gradient of the window sums.

    Returns:
        Tensor: (..., H, W) gradient of ``t`` (a strided view).
    """
    full = _window_sum(_window_sum(F.pad(g, (2, 2, 2, 2)), -2), -1)
    # Padded row 0 is a copy of row 1 of t (padded index 2), row H + 1 a
    # copy of row H - 2 (padded index H - 1); columns alike.
    full[..., 2, :] += full[..., 0, :]
    full[..., -3, :] += full[..., -1, :]
    full[..., 2] += full[..., 0]
    full[..., -3] += full[..., -1]
    return full[..., 1:-1, 1:-1]


class _SSIMFunction(torch.autograd.Function):
    """SSIM with a hand-written backward through the window statistics."""

    @staticmethod
    def forward(ctx: FunctionCtx, x: Tensor, y: Tensor, c1: float, c2: float,
                y_stats: Optional[Stats]) -> Tensor:
        terms = SSIM.terms(x, y, c1, c2, y_stats)
        ssim = terms['ssim']
        grad_x, grad_y = ctx.needs_input_grad[:2]
        # dS/dmu_x = 18 S (Sy (1/a - 1/b) - Sx (1/c - 1/d)),
        # dS/dE[xx] = -81 S / d, dS/dE[xy] = 162 S / b in the units of
        # SSIM.terms; the 1/9 of each window mean moves to the adjoint.
        # b = 2 Cxy + 81 c2 crosses zero where x and y are anti-correlated,
        # so S / a and S / b are taken as b / (c d) and a / (c d): never a
        # division by a or b (1 / b is inf where b == 0, and inf * S = NaN).
        # c and d are bounded below by 81 c1 and 81 c2.
        inv_cd = (terms['c'] * terms['d']).reciprocal_()
        s_a = terms['b'] * inv_cd
        s_b = terms['a'] * inv_cd
        lum = s_a.sub_(s_b)
        con = ssim / terms['c'] - ssim / terms['d']
        q_mean_x = q_mean_y = None
        if grad_x:
            q_mean_x = (terms['sum_y'] * lum).sub_(terms['sum_x'] * con)
            q_mean_x.mul_(2)
        if grad_y:
            q_mean_y = (terms['sum_x'] * lum).sub_(terms['sum_y'] * con)
            q_mean_y.mul_(2)
        q_sq = (ssim / terms['d']).mul_(18)
        q_xy = (terms['a'] * inv_cd).mul_(18)
        ctx.save_for_backward(x, y, q_mean_x, q_mean_y, q_sq, q_xy)
        return ssim

    @staticmethod
    @once_differentiable
    def backward(ctx: FunctionCtx,
                 grad: Tensor) -> Tuple[Optional[Tensor], ...]:
        x, y, q_mean_x, q_mean_y, q_sq, q_xy = ctx.saved_tensors
        r_sq = _box_sum_adjoint(grad * q_sq)
        r_xy = _box_sum_adjoint(grad * q_xy)
        grads = []
        for own, other, q_mean in ((x, y, q_mean_x), (y, x, q_mean_y)):
            if q_mean is None:
                grads.append(None)
                continue
            g = _box_sum_adjoint(grad * q_mean).addcmul(own, r_sq, value=-1)
            g.addcmul_(other, r_xy)
            grads.append(_sum_to(g, own.shape))
        return grads[0], grads[1], None, None, None


def _sum_to(t: Tensor, shape: torch.Size) -> Tensor:
    """Sum a broadcast gradient back to ``shape``."""
    lead = t.dim() - len(shape)
    dims = list(range(lead)) + [
        lead + i
        for i, s in enumerate(shape) if s == 1 and t.shape[lead + i] != 1
    ]
    return t.sum(dims, keepdim=True).view(shape) if dims else t


class SSIM(nn.Module):
    """Per-pixel structural similarity, 3x3 box window, reflection padding.

    x and y broadcast (e.g. S sources (B, S, C, H, W) against their target
    (B, 1, C, H, W)); the statistics of each input are computed on its own
    shape, so a target's once for all its sources. The window statistics
    are separable (rows of three, then three rows) and centred: the
    variances and the covariance come from differences inside the window
    (combined across rows with Chan's formula), not from
    ``E[x^2] - E[x]^2``, which loses up to ~6e-4 of SSIM to float32
    cancellation in bright flat regions (here: within 6e-7 of float64).
    With gradient, the backward is written by hand (adjoints of three window
    sums per input that needs one; three saved maps).

    Args:
        c1 (float): Stabiliser of the luminance term. Defaults to 0.01 ** 2.
        c2 (float): Stabiliser of the contrast-structure term.
            Defaults to 0.03 ** 2.
    """

    def __init__(self, c1: float = 0.01**2, c2: float = 0.03**2) -> None:
        super().__init__()
        self.c1 = c1
        self.c2 = c2

    @staticmethod
    def stats(img: Tensor) -> Dict[str, Tensor]:
        """The window statistics of one input, for :meth:`terms`.

        A target compared with several sources (scales, losses) can have
        them computed once and passed as ``y_stats``.

        Args:
            img (Tensor): (..., H, W) image.

        Returns:
            dict[str, Tensor]: ``sum`` (window sums), ``var`` (81 x the
            window variance), ``diffs`` and ``row_diffs`` (the in-row and
            between-row differences the covariance needs).
        """
        padded = _pad_reflect(img)
        diffs = _window_diffs(padded, -1)
        row_sum = _window_sum(padded, -1)
        row_diffs = _window_diffs(row_sum, -2)
        return dict(
            sum=_window_sum(row_sum, -2),
            var=_centred(
                _pair_sum(diffs, diffs), _pair_sum(row_diffs, row_diffs)),
            diffs=diffs,
            row_diffs=row_diffs)

    @staticmethod
    def terms(x: Tensor,
              y: Tensor,
              c1: float,
              c2: float,
              y_stats: Optional[Stats] = None) -> Dict[str, Tensor]:
        """SSIM and its four factors, in units of the window sums.

        With window sums ``Sx = 9 mu_x`` and centred sums ``Vx = 81 var_x``,
        ``Cxy = 81 cov``: ``a = 2 Sx Sy + 81 c1``, ``b = 2 Cxy + 81 c2``,
        ``c = Sx^2 + Sy^2 + 81 c1``, ``d = Vx + Vy + 81 c2`` and
        ``SSIM = a b / (c d)`` (the factors 81 cancel).

        Args:
            x (Tensor): (..., H, W) image, broadcastable with ``y``.
            y (Tensor): (..., H, W) image.
            c1 (float): Luminance stabiliser.
            c2 (float): Contrast-structure stabiliser.
            y_stats (dict, optional): :meth:`stats` of ``y``, computed
                beforehand. Defaults to None (computed here).

        Returns:
            dict[str, Tensor]: ``ssim``, ``a``, ``b``, ``c``, ``d`` of the
            broadcast shape, ``sum_x`` and ``sum_y`` of their inputs'.
        """
        sx = SSIM.stats(x)
        sy = SSIM.stats(y) if y_stats is None else y_stats
        var = sx['var'] + sy['var']
        cov = _centred(
            _pair_sum(sx['diffs'], sy['diffs']),
            _pair_sum(sx['row_diffs'], sy['row_diffs']))
        sum_x, sum_y = sx['sum'], sy['sum']
        a = (sum_x * sum_y).mul_(2).add_(81 * c1)
        b = cov.mul_(2).add_(81 * c2)
        c = (sum_x * sum_x + sum_y * sum_y).add_(81 * c1)
        d = var.add_(81 * c2)
        ssim = (a * b).div_(c * d)
        return dict(ssim=ssim, a=a, b=b, c=c, d=d, sum_x=sum_x, sum_y=sum_y)

    def forward(self,
                x: Tensor,
                y: Tensor,
                y_stats: Optional[Stats] = None) -> Tensor:
        """Compute the SSIM map.

        Args:
            x (Tensor): (..., C, H, W) image, broadcastable with ``y``.
            y (Tensor): (..., C, H, W) image.
            y_stats (dict, optional): :meth:`stats` of ``y`` (which then
                must not require grad). Defaults to None.

        Returns:
            Tensor: SSIM in [-1, 1] of the broadcast shape of x and y, 1 for
            identical windows.
        """
        if y_stats is not None and y.requires_grad:
            raise ValueError('SSIM: y_stats are for an input without '
                             'gradient; y requires grad')
        if torch.is_grad_enabled() and (x.requires_grad or y.requires_grad):
            return _SSIMFunction.apply(x, y, self.c1, self.c2, y_stats)
        with torch.no_grad():
            return self.terms(x, y, self.c1, self.c2, y_stats)['ssim']
