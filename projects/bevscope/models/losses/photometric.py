"""Photometric reprojection losses (paper Eq. 5-7).

``pe(a, b) = alpha * (1 - SSIM(a, b)) / 2 + (1 - alpha) * |a - b|``, averaged
over colour channels, then a per-pixel minimum over the source views
(Monodepth2's minimum reprojection), optionally with the unwarped sources as
extra candidates (automasking), averaged over the counted pixels and over
scales. Images are expected in [0, 1].
"""
from typing import Dict, List, Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..geometry import at_least_fp32, no_autocast
from .utils import masked_mean

MultiScale = Union[Tensor, Sequence[Tensor]]
LossOutput = Union[Tensor, Tuple[Tensor, Dict[str, MultiScale]]]


class SSIM(nn.Module):
    """Per-pixel structural similarity, 3x3 box window, reflection padding.

    The five local means mu_x, mu_y, E[x^2], E[y^2], E[xy] come from ONE
    ``avg_pool2d`` over the channel-stacked reflection-padded
    ``[x, y, x*x, y*y, x*y]`` (one pooling kernel instead of five; padding
    commutes with the products, so x and y are padded once each).

    Args:
        c1 (float): Stabiliser of the luminance term. Defaults to 0.01 ** 2.
        c2 (float): Stabiliser of the contrast-structure term.
            Defaults to 0.03 ** 2.
    """

    def __init__(self, c1: float = 0.01**2, c2: float = 0.03**2) -> None:
        super().__init__()
        self.c1 = c1
        self.c2 = c2

    def local_means(self, x: Tensor, y: Tensor) -> Tuple[Tensor, ...]:
        """3x3 means of x, y, x*x, y*y and x*y in one pooling pass.

        Args:
            x (Tensor): (M, C, H, W) image.
            y (Tensor): (M, C, H, W) image.

        Returns:
            tuple[Tensor]: mu_x, mu_y, E[x^2], E[y^2], E[xy], each
            (M, C, H, W).
        """
        x = F.pad(x, (1, 1, 1, 1), mode='reflect')
        y = F.pad(y, (1, 1, 1, 1), mode='reflect')
        stacked = torch.cat([x, y, x * x, y * y, x * y], dim=1)
        mu_x, mu_y, e_xx, e_yy, e_xy = F.avg_pool2d(
            stacked, 3, stride=1).chunk(
                5, dim=1)
        # Copies, so that autograd keeps these two alive for backward, not
        # the whole five-mean tensor they would be views of.
        return mu_x.clone(), mu_y.clone(), e_xx, e_yy, e_xy

    def forward(self, x: Tensor, y: Tensor) -> Tensor:
        """Compute the SSIM map.

        Args:
            x (Tensor): (..., C, H, W) image, broadcastable with ``y``.
            y (Tensor): (..., C, H, W) image.

        Returns:
            Tensor: (..., C, H, W) SSIM in [-1, 1], 1 for identical windows.
        """
        x, y = torch.broadcast_tensors(x, y)
        c, h, w = x.shape[-3:]
        mu_x, mu_y, e_xx, e_yy, e_xy = self.local_means(
            x.reshape(-1, c, h, w), y.reshape(-1, c, h, w))
        mu_xy = mu_x * mu_y
        mu_sq = mu_x * mu_x + mu_y * mu_y
        num = (2 * mu_xy + self.c1) * (2 * (e_xy - mu_xy) + self.c2)
        den = (mu_sq + self.c1) * (e_xx + e_yy - mu_sq + self.c2)
        return (num / den).reshape(x.shape)


def min_reprojection(
        pe: Tensor,
        valid: Optional[Tensor] = None,
        pe_identity: Optional[Tensor] = None) -> Dict[str, Tensor]:
    """Per-pixel minimum of the photometric error over candidate sources.

    Invalid warped pixels cost +inf, so they never win; a pixel where no
    candidate is valid is not counted. With ``pe_identity`` (automasking)
    the unwarped sources compete too; ties go to them deterministically, so
    pixels that match as well without warping as with it carry no gradient.

    Args:
        pe (Tensor): (B, S, 1, H, W) error of each warped source.
        valid (Tensor, optional): (B, S, 1, H, W) bool, where each warped
            source is defined. Defaults to None (all valid).
        pe_identity (Tensor, optional): (B, S_id, 1, H, W) error of the
            unwarped sources. Defaults to None (no automasking).

    Returns:
        dict: ``loss`` (B, 1, H, W) the minimum (0 where not counted);
        ``index`` (B, 1, H, W) long, the winning candidate in
        ``cat([identity, warped])`` order (S_id + s for warped source s);
        ``counted`` (B, 1, H, W) bool, some candidate is valid;
        ``automask`` (B, 1, H, W) bool, a warped source wins.
    """
    if valid is not None:
        pe = pe.masked_fill(~valid.bool(), float('inf'))
    loss, index = pe.min(dim=1)
    n_id = 0 if pe_identity is None else pe_identity.shape[1]
    index = index + n_id
    warped_wins = torch.ones_like(loss, dtype=torch.bool)
    if pe_identity is not None:
        id_loss, id_index = pe_identity.min(dim=1)
        warped_wins = loss < id_loss
        loss = torch.where(warped_wins, loss, id_loss)
        index = torch.where(warped_wins, index, id_index)
    counted = torch.isfinite(loss)
    return dict(
        loss=torch.where(counted, loss, torch.zeros_like(loss)),
        index=index,
        counted=counted,
        automask=warped_wins & counted)


def _as_list(x: Optional[MultiScale], n: int, name: str) -> List:
    """One entry per scale: a list as is, a tensor or None repeated."""
    if isinstance(x, (list, tuple)):
        if len(x) != n:
            raise ValueError(f'{name} has {len(x)} scales, warped has {n}')
        return list(x)
    return [x] * n


def _check(name: str, x: Optional[Tensor], shape: Sequence[Optional[int]],
           dims: str) -> None:
    """Raise a ValueError naming ``name`` unless ``x`` matches ``shape``."""
    if x is None:
        return
    if x.dim() != len(shape) or any(s is not None and s != d
                                    for s, d in zip(shape, x.shape)):
        raise ValueError(f'{name} must be {dims}, got {tuple(x.shape)}')


@MODELS.register_module()
class PhotometricLoss(nn.Module):
    """Minimum reprojection photometric loss (Monodepth2; paper Eq. 5-6).

    Sources may be temporal (t-1, t+1), spatial (neighbour cameras at t,
    small overlap: pass ``valid``) or spatio-temporal; any number of them.

    Args:
        alpha (float): Weight of the SSIM term. Defaults to 0.85.
        automask (bool): Use the unwarped sources (``identity``) as extra
            candidates of the minimum. Defaults to True.
        loss_weight (float): Multiplies the loss. Defaults to 1.0.
    """

    def __init__(self,
                 alpha: float = 0.85,
                 automask: bool = True,
                 loss_weight: float = 1.0) -> None:
        super().__init__()
        self.alpha = alpha
        self.automask = automask
        self.loss_weight = loss_weight
        self.ssim = SSIM()

    def error(self, pred: Tensor, target: Tensor) -> Dict[str, Tensor]:
        """Photometric error ``pe`` and SSIM, averaged over channels.

        Args:
            pred (Tensor): (B, S, C, H, W) images.
            target (Tensor): (B, C, H, W) target image.

        Returns:
            dict: ``pe`` (B, S, 1, H, W) and ``ssim`` (B, S, 1, H, W).
        """
        target = target.unsqueeze(1)
        ssim = self.ssim(pred, target)
        dssim = ((1 - ssim) / 2).clamp(0, 1)
        l1 = (pred - target).abs()
        pe = self.alpha * dssim + (1 - self.alpha) * l1
        return dict(
            pe=pe.mean(2, keepdim=True), ssim=ssim.mean(2, keepdim=True))

    def forward(self,
                target: Tensor,
                warped: MultiScale,
                valid: Optional[MultiScale] = None,
                identity: Optional[Tensor] = None,
                return_map: bool = False) -> LossOutput:
        """Compute the loss.

        Args:
            target (Tensor): (B, 3, H, W) target image in [0, 1].
            warped (Tensor | list[Tensor]): (B, S, 3, H, W) sources warped
                into the target, or one such tensor per scale (each warped
                at input resolution with upsampled disparity).
            valid (Tensor | list[Tensor], optional): (B, S, 1, H, W) bool,
                where each warped source is defined, per scale or shared.
                Defaults to None (all valid).
            identity (Tensor, optional): (B, S_id, 3, H, W) raw unwarped
                sources for automasking (ignored if ``automask`` is False).
                Defaults to None.
            return_map (bool): Also return the per-pixel maps.
                Defaults to False.

        Returns:
            Tensor | tuple: Scalar loss times ``loss_weight``; with
            ``return_map``, also a dict of (B, 1, H, W) maps ``loss``,
            ``index``, ``counted``, ``automask`` (lists over scales when
            ``warped`` is a list), see :func:`min_reprojection`.
        """
        return self._forward(target, warped, valid, identity, None, return_map)

    def _forward(self, target: Tensor, warped: MultiScale,
                 valid: Optional[MultiScale], identity: Optional[Tensor],
                 sources_raw: Optional[Tensor],
                 return_map: bool) -> LossOutput:
        """Shared body of the plain and the adaptive loss."""
        scales = list(warped) if isinstance(warped,
                                            (list, tuple)) else [warped]
        valids = _as_list(valid, len(scales), 'valid')
        _check('target', target, (None, 3, None, None), '(B, 3, H, W)')
        b, _, h, w = target.shape
        for warped_s, valid_s in zip(scales, valids):
            _check('warped', warped_s, (b, None, 3, h, w), '(B, S, 3, H, W)')
            _check('valid', valid_s, (b, warped_s.shape[1], 1, h, w),
                   '(B, S, 1, H, W) like warped')
        _check('identity', identity, (b, None, 3, h, w), '(B, S_id, 3, H, W)')
        if not self.automask:
            identity = None
        with no_autocast(target):
            target = at_least_fp32(target)
            id_err = None
            if identity is not None:
                id_err = self.error(at_least_fp32(identity), target)
            weights = self.candidate_weights(target, sources_raw, id_err)
            losses, maps = [], []
            for warped_s, valid_s in zip(scales, valids):
                pe = self.error(at_least_fp32(warped_s), target)['pe']
                result = min_reprojection(
                    pe, valid_s, None if id_err is None else id_err['pe'])
                if weights is not None:
                    result['weight'] = weights.gather(
                        1, result['index'].unsqueeze(1)).squeeze(1)
                    result['loss'] = result['loss'] * result['weight']
                losses.append(masked_mean(result['loss'], result['counted']))
                maps.append(result)
            loss = self.loss_weight * torch.stack(losses).mean()
        if not return_map:
            return loss
        merged = {k: [m[k] for m in maps] for k in maps[0]}
        if not isinstance(warped, (list, tuple)):
            merged = {k: v[0] for k, v in merged.items()}
        return loss, merged

    def candidate_weights(
            self, target: Tensor, sources_raw: Optional[Tensor],
            id_err: Optional[Dict[str, Tensor]]) -> Optional[Tensor]:
        """Per-candidate pixel weights of the minimum; None: unweighted.

        Args:
            target (Tensor): (B, 3, H, W) raw target.
            sources_raw (Tensor, optional): (B, S, 3, H, W) raw sources.
            id_err (dict, optional): :meth:`error` of the automasking
                sources, ``pe`` and ``ssim`` (B, S_id, 1, H, W).

        Returns:
            Tensor, optional: (B, S_id + S, 1, H, W) weights.
        """
        return None


@MODELS.register_module()
class AdaptivePhotometricLoss(PhotometricLoss):
    """Adaptive photometric loss (paper Eq. 7): ``(1 - S) * L_p``.

    ``S`` is the per-pixel SSIM (channel mean, clamped to [0, 1], no
    gradient) between the raw target and the raw source that attains the
    per-pixel minimum of ``L_p`` (for an unwarped automasking candidate,
    that unwarped source). Static regions, where target and source agree
    already, get a small weight; changing ones (moving objects) a large one.
    The paper's prose argues the opposite, hence ``weight='ssim'``.

    Args:
        alpha (float): Weight of the SSIM term. Defaults to 0.85.
        automask (bool): Use the unwarped sources as extra candidates.
            Defaults to True.
        loss_weight (float): Multiplies the loss. Defaults to 1.0.
        weight (str): ``'one_minus_ssim'`` (Eq. 7) or ``'ssim'``.
            Defaults to 'one_minus_ssim'.
    """

    WEIGHTS = ('one_minus_ssim', 'ssim')

    def __init__(self,
                 alpha: float = 0.85,
                 automask: bool = True,
                 loss_weight: float = 1.0,
                 weight: str = 'one_minus_ssim') -> None:
        super().__init__(alpha, automask, loss_weight)
        if weight not in self.WEIGHTS:
            raise ValueError(f'AdaptivePhotometricLoss: weight must be one of '
                             f'{self.WEIGHTS}, got {weight!r}')
        self.weight = weight

    def forward(self,
                target: Tensor,
                warped: MultiScale,
                valid: Optional[MultiScale] = None,
                identity: Optional[Tensor] = None,
                sources_raw: Optional[Tensor] = None,
                return_map: bool = False) -> LossOutput:
        """Compute the loss.

        Args:
            target (Tensor): (B, 3, H, W) raw target image in [0, 1].
            warped (Tensor | list[Tensor]): (B, S, 3, H, W) warped sources,
                or one such tensor per scale.
            valid (Tensor | list[Tensor], optional): (B, S, 1, H, W) bool.
                Defaults to None (all valid).
            identity (Tensor, optional): (B, S_id, 3, H, W) raw unwarped
                sources for automasking. Defaults to None.
            sources_raw (Tensor): (B, S, 3, H, W) the raw (unwarped) sources
                matching the S warped ones. Required.
            return_map (bool): Also return the per-pixel maps (adds
                ``weight``). Defaults to False.

        Returns:
            Tensor | tuple: As :meth:`PhotometricLoss.forward`.
        """
        if sources_raw is None:
            raise ValueError('AdaptivePhotometricLoss needs sources_raw '
                             '(B, S, 3, H, W)')
        first = warped[0] if isinstance(warped, (list, tuple)) else warped
        _check('sources_raw', sources_raw, first.shape, '(B, S, 3, H, W) '
               'like warped')
        return self._forward(target, warped, valid, identity, sources_raw,
                             return_map)

    @torch.no_grad()
    def candidate_weights(self, target: Tensor, sources_raw: Tensor,
                          id_err: Optional[Dict[str, Tensor]]) -> Tensor:
        """Weights of every candidate in ``cat([identity, warped])`` order.

        Args:
            target (Tensor): (B, 3, H, W) raw target.
            sources_raw (Tensor): (B, S, 3, H, W) raw sources.
            id_err (dict, optional): :meth:`error` of the automasking
                sources; its SSIM is that of the unwarped candidates.

        Returns:
            Tensor: (B, S_id + S, 1, H, W) weights in [0, 1], no gradient.
        """
        sim = self.error(at_least_fp32(sources_raw), target)['ssim']
        if id_err is not None:
            sim = torch.cat([id_err['ssim'], sim], dim=1)
        sim = sim.clamp(0, 1)
        return 1 - sim if self.weight == 'one_minus_ssim' else sim
