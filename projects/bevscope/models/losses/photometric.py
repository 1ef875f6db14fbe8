"""Photometric reprojection losses (paper Eq. 5-7).

``pe(a, b) = alpha * (1 - SSIM(a, b)) / 2 + (1 - alpha) * |a - b|``, averaged
over colour channels, then a per-pixel minimum over the source views
(Monodepth2's minimum reprojection), optionally with the unwarped sources as
extra candidates (automasking), averaged over the counted pixels and over
scales. Images are expected in [0, 1].

Eq. 5 (``pe``) is written twice: :meth:`PhotometricLoss.error` here, on
:class:`~.ssim.SSIM`, and the compiled CPU kernel
``projects/bevscope/ops/photometric_cpu.cpp`` (dispatched by
``projects/bevscope/ops/photometric.py``), which gives the same values to
float rounding; a change to one is a change to both
(``tests/ops/test_photometric_cpu.py`` compares them).
"""
from typing import Dict, List, Optional, Sequence, Tuple, Union

import torch
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ...ops.photometric import fused_photometric_error, kernel_applies
from ..geometry import at_least_fp32, no_autocast
from .ssim import SSIM, Stats
from .utils import masked_mean

MultiScale = Union[Tensor, Sequence[Tensor]]
LossOutput = Union[Tensor, Tuple[Tensor, Dict[str, MultiScale]]]

__all__ = [
    'SSIM', 'AdaptivePhotometricLoss', 'PhotometricLoss', 'min_reprojection'
]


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


def _column_bands(cols: List[bool], width: int) -> List[Tuple[int, int]]:
    """The runs of True columns, each widened by the SSIM window's one
    column each side, as ``[start, stop)`` ranges; runs whose widened
    ranges would touch are merged (a widened column is never a True one
    of another run, so separate bands may share it)."""
    bands: List[Tuple[int, int]] = []
    for x, on in enumerate(cols):
        if not on:
            continue
        start, stop = max(x - 1, 0), min(x + 2, width)
        if bands and start <= bands[-1][1]:
            bands[-1] = (bands[-1][0], stop)
        else:
            bands.append((start, stop))
    return bands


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
        cpu_kernel (bool): On the CPU, compute :meth:`error` of float32
            images whose target needs no gradient with the compiled kernel
            of ``projects/bevscope/ops`` (the same values to float
            rounding, several times faster); elsewhere, or where it cannot
            be built, the PyTorch formulation. Defaults to True.
    """

    def __init__(self,
                 alpha: float = 0.85,
                 automask: bool = True,
                 loss_weight: float = 1.0,
                 cpu_kernel: bool = True) -> None:
        super().__init__()
        if not 0 <= alpha <= 1:
            raise ValueError(f'{type(self).__name__}: alpha must lie in '
                             f'[0, 1], got {alpha}')
        self.alpha = alpha
        self.automask = automask
        self.loss_weight = loss_weight
        self.cpu_kernel = cpu_kernel
        self.ssim = SSIM()

    def uses_kernel(self, pred: Tensor, target: Tensor) -> bool:
        """Whether :meth:`error` of these inputs runs the CPU kernel."""
        return self.cpu_kernel and kernel_applies(pred, target)

    def error(self,
              pred: Tensor,
              target: Tensor,
              target_stats: Optional[Stats] = None) -> Dict[str, Tensor]:
        """Photometric error ``pe`` and SSIM, averaged over channels.

        Args:
            pred (Tensor): (B, S, C, H, W) images.
            target (Tensor): (B, C, H, W) target image.
            target_stats (dict, optional): ``SSIM.stats`` of
                ``target[:, None]``, shared by the calls of one target
                (unused by the CPU kernel). Defaults to None (computed
                here).

        Returns:
            dict: ``pe`` (B, S, 1, H, W) and ``ssim`` (B, S, 1, H, W), the
            latter without gradient (it serves the adaptive weight).
        """
        if self.uses_kernel(pred, target):
            pe, ssim = fused_photometric_error(pred, target, self.alpha,
                                               self.ssim.c1, self.ssim.c2)
            return dict(pe=pe, ssim=ssim)
        target = target.unsqueeze(1)
        ssim = self.ssim(pred, target, target_stats)
        dssim = ((1 - ssim) / 2).clamp(0, 1)
        l1 = (pred - target).abs()
        pe = self.alpha * dssim + (1 - self.alpha) * l1
        return dict(
            pe=pe.mean(2, keepdim=True),
            ssim=ssim.detach().mean(2, keepdim=True))

    def warped_error(self,
                     warped: Tensor,
                     target: Tensor,
                     valid: Optional[Tensor] = None,
                     target_stats: Optional[Stats] = None,
                     max_share: float = 0.75) -> Tensor:
        """``error(warped, target)['pe']`` where it can count.

        Where ``valid`` confines a source to bands of columns (a neighbour
        camera's view covers its overlap only: a band at one edge of each
        target, together about a third of the width), its error is
        computed on those bands plus one column each side, the SSIM
        window's reach, and is 0 outside (where the warp is invalid and
        never counted). Inside the band the values, and the
        gradients everywhere, are those of the whole image: the window of
        every valid pixel sees the same neighbours, and reflection padding
        only meets a true image border or a column outside the band.

        Args:
            warped (Tensor): (B, S, C, H, W) warped sources.
            target (Tensor): (B, C, H, W) target image.
            valid (Tensor, optional): (B, S, 1, H, W) bool. Defaults to
                None (whole images).
            target_stats (dict, optional): ``SSIM.stats`` of the whole
                target, used when the whole width is computed.
            max_share (float): Crop only when the bands cover less than
                this share of the S images' columns. Defaults to 0.75.

        Returns:
            Tensor: (B, S, 1, H, W) photometric error.
        """
        if valid is None:
            return self.error(warped, target, target_stats)['pe']
        width = warped.shape[-1]
        columns = valid.flatten(2, 3).any(2).any(0)  # (S, W)
        bands = [_column_bands(cols, width) for cols in columns.tolist()]
        cropped = sum(b - a for source in bands for a, b in source)
        if cropped >= max_share * width * len(bands) or not cropped:
            # (nothing valid: the whole computation keeps the graph)
            return self.error(warped, target, target_stats)['pe']
        # split, not sliced: the backward concatenates the bands' gradients
        # (zeros between them) instead of zero-filling a whole image for
        # each band
        per_source = []
        for source, runs in zip(warped.split(1, dim=1), bands):
            edges = [0] + [x for run in runs for x in run] + [width]
            widths = [b - a for a, b in zip(edges[:-1], edges[1:])]
            parts = []
            for k, (src, tgt) in enumerate(
                    zip(source.split(widths, -1), target.split(widths, -1))):
                if k % 2:  # a band; the even parts lie between them
                    parts.append(self.error(src, tgt)['pe'])
                else:
                    parts.append(
                        src.new_zeros(src.shape[:2] + (1, ) + src.shape[-2:]))
            per_source.append(torch.cat(parts, -1))
        return torch.cat(per_source, 1)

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
        return self._forward(target, warped, valid,
                             identity if self.automask else None, None, None,
                             return_map)

    def _forward(self, target: Tensor, warped: MultiScale,
                 valid: Optional[MultiScale], identity: Optional[Tensor],
                 adjacent: Optional[Tensor], source_frames: Optional[Tensor],
                 return_map: bool) -> LossOutput:
        """Shared body of the plain and the adaptive loss.

        ``identity`` are the automasking candidates (None: no automasking),
        ``adjacent`` the frames of the adaptive weight (None: unweighted).
        """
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
        _check('identity', adjacent, (b, None, 3, h, w), '(B, S_t, 3, H, W)')
        with no_autocast(target):
            target = at_least_fp32(target)
            # the target's window statistics, once for all its comparisons
            # (the CPU kernel computes them in its pass)
            stats = None
            if not (target.requires_grad
                    or self.uses_kernel(target.unsqueeze(1), target)):
                stats = SSIM.stats(target.unsqueeze(1))
            id_err = adj_err = None
            if identity is not None:
                id_err = self.error(at_least_fp32(identity), target, stats)
            if adjacent is not None:
                adj_err = id_err if adjacent is identity else self.error(
                    at_least_fp32(adjacent), target, stats)
            losses, maps = [], []
            for warped_s, valid_s in zip(scales, valids):
                pe = self.warped_error(
                    at_least_fp32(warped_s), target, valid_s, stats)
                result = min_reprojection(
                    pe, valid_s, None if id_err is None else id_err['pe'])
                if adj_err is not None:
                    result['weight'] = self.pixel_weight(
                        pe, valid_s, adj_err, source_frames)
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


@MODELS.register_module()
class AdaptivePhotometricLoss(PhotometricLoss):
    """Adaptive photometric loss (paper Eq. 7): ``w * L_p``, w = S or 1 - S.

    Eq. 7 defines ``S`` as the per-pixel SSIM of the adjacent frames
    ``I_i^t, I_i^s`` of one camera i: the raw target and a raw (unwarped)
    adjacent frame of the same camera, channel mean, clamped to [0, 1], no
    gradient. Read per pixel (docs/design.md "Losses"): ``s`` is the adjacent
    frame whose candidates (its warp, and its unwarped copy with
    automasking) attain the lowest error among the same camera's temporal
    candidates, and ``1 - S_s`` multiplies the pixel's loss whichever
    candidate wins it, a neighbour camera's view included. ``S`` is never
    taken between two cameras: the same pixel coordinates of two cameras
    show unrelated content.

    Which weight: read literally, Eq. 7's ``1 - S`` gives static regions,
    where the frames agree already, a small weight and changing ones
    (moving objects) a large one; the paper's stated aim is the opposite
    (Introduction: "lessen the weight according to rapidly moving
    objects"; Sec. III-C: "pay less attention to areas with significant
    frame transitions"), which is the weight ``S``. Measured (3 seeds,
    docs/results/table3_adaptive.md), ``S`` beat no weight beyond the seed
    spread on the dynamic subset, on moving objects and on all samples,
    ``1 - S`` on none; so ``weight='ssim'`` is the default and
    ``'one_minus_ssim'`` is Eq. 7 read literally.

    Args:
        alpha (float): Weight of the SSIM term. Defaults to 0.85.
        automask (bool): Use the unwarped adjacent frames as extra
            candidates of the minimum. Defaults to True.
        loss_weight (float): Multiplies the loss. Defaults to 1.0.
        weight (str): ``'ssim'`` (the paper's aim) or
            ``'one_minus_ssim'`` (Eq. 7 literally). Defaults to 'ssim'.
        cpu_kernel (bool): As :class:`PhotometricLoss`. Defaults to True.
    """

    WEIGHTS = ('ssim', 'one_minus_ssim')

    def __init__(self,
                 alpha: float = 0.85,
                 automask: bool = True,
                 loss_weight: float = 1.0,
                 weight: str = 'ssim',
                 cpu_kernel: bool = True) -> None:
        super().__init__(alpha, automask, loss_weight, cpu_kernel)
        if weight not in self.WEIGHTS:
            raise ValueError(f'AdaptivePhotometricLoss: weight must be one of '
                             f'{self.WEIGHTS}, got {weight!r}')
        self.weight = weight

    def forward(self,
                target: Tensor,
                warped: MultiScale,
                valid: Optional[MultiScale] = None,
                identity: Optional[Tensor] = None,
                source_frames: Optional[Sequence[int]] = None,
                return_map: bool = False) -> LossOutput:
        """Compute the loss.

        Args:
            target (Tensor): (B, 3, H, W) raw target image in [0, 1].
            warped (Tensor | list[Tensor]): (B, S, 3, H, W) warped sources,
                or one such tensor per scale.
            valid (Tensor | list[Tensor], optional): (B, S, 1, H, W) bool.
                Defaults to None (all valid).
            identity (Tensor): (B, S_t, 3, H, W) the raw (unwarped)
                adjacent frames of the target's camera: they give ``S``
                and, with ``automask``, are the automasking candidates.
                Required.
            source_frames (Sequence[int], optional): For each of the S
                warped sources, the index in ``identity`` of the frame it
                is a warp of, or -1 for another camera's view (spatial,
                spatio-temporal). Defaults to None: source s is frame s
                (needs S == S_t).
            return_map (bool): Also return the per-pixel maps (adds
                ``weight``). Defaults to False.

        Returns:
            Tensor | tuple: As :meth:`PhotometricLoss.forward`.
        """
        if identity is None:
            raise ValueError('AdaptivePhotometricLoss needs identity, the '
                             'raw adjacent frames of the same camera '
                             '(B, S_t, 3, H, W), for S of Eq. 7')
        first = warped[0] if isinstance(warped, (list, tuple)) else warped
        num_src, num_adj = first.shape[1], identity.shape[1]
        if source_frames is None:
            if num_src != num_adj:
                raise ValueError(f'AdaptivePhotometricLoss: {num_src} warped '
                                 f'sources and {num_adj} adjacent frames; '
                                 f'give source_frames')
            source_frames = range(num_src)
        frames = torch.as_tensor(
            list(source_frames), dtype=torch.long, device=first.device)
        known = (frames >= -1) & (frames < num_adj)
        if frames.shape != (num_src, ) or not known.all():
            raise ValueError(f'AdaptivePhotometricLoss: source_frames must '
                             f'give each of the {num_src} warped sources an '
                             f'adjacent frame in [0, {num_adj}) or -1, got '
                             f'{frames.tolist()}')
        return self._forward(target, warped, valid,
                             identity if self.automask else None, identity,
                             frames, return_map)

    @torch.no_grad()
    def pixel_weight(self, pe: Tensor, valid: Optional[Tensor],
                     adj_err: Dict[str, Tensor], frames: Tensor) -> Tensor:
        """``1 - S`` (or ``S``) of the best adjacent frame of each pixel.

        Args:
            pe (Tensor): (B, S, 1, H, W) error of the warped sources.
            valid (Tensor, optional): (B, S, 1, H, W) bool.
            adj_err (dict): :meth:`error` of the adjacent frames, ``pe``
                and ``ssim`` (B, S_t, 1, H, W).
            frames (Tensor): (S, ) long, the adjacent frame of each warped
                source, -1 for another camera's view.

        Returns:
            Tensor: (B, 1, H, W) weights in [0, 1], no gradient.
        """
        if valid is not None:
            pe = pe.masked_fill(~valid.bool(), float('inf'))
        best = torch.full_like(adj_err['pe'], float('inf'))
        temporal = frames >= 0
        if temporal.any():
            own = pe[:, temporal]
            index = frames[temporal].view(1, -1, 1, 1, 1).expand_as(own)
            best = best.scatter_reduce(1, index, own, 'amin')
        if self.automask:
            best = torch.minimum(best, adj_err['pe'])
        # no valid temporal candidate: the frame that looks most alike
        best = torch.where(
            torch.isinf(best).all(1, keepdim=True), adj_err['pe'], best)
        # the first frame of least error (argmin's choice), by comparisons:
        # an argmin over a short dim 1 is several times slower on CPU
        least, sim = best[:, 0], adj_err['ssim'][:, 0]
        for k in range(1, best.shape[1]):
            better = best[:, k] < least
            least = torch.where(better, best[:, k], least)
            sim = torch.where(better, adj_err['ssim'][:, k], sim)
        sim = sim.clamp(0, 1)
        return 1 - sim if self.weight == 'one_minus_ssim' else sim
