"""View synthesis: the self-supervised depth terms of a surround rig.

Pure functions, one per idea, that :class:`BEVScope` composes into its
depth losses (docs/design.md "Losses"): the network's disparity as metric
depth (focal-normalised or not), the photometric source views of every
camera, the warps into the target, the photometric terms, edge-aware
smoothness and the pose- and depth-consistency terms. Every input is a
preprocessed batch of ``SurroundDepthDataPreprocessor`` (``imgs_raw``
(B, N, T, 3, H, W), ``cam2img`` / ``cam2ego`` / ``ego2global``
(B, N, T, 4, 4); index 0 of T is the target frame) or taken from one.

Photometric sources (``sources``): ``temporal`` (the adjacent frames of
the same camera, a given motion), ``spatial`` (the two ring neighbours at
t, known extrinsics and per-camera ego poses: metric scale) and
``spatio_temporal`` (ring neighbours at t +- 1, the neighbour's motion
composed with the extrinsics). Warped pixels outside a source image never
win; the unwarped temporal sources are the automasking candidates.
``spatial_mode`` says where the cross-camera sources go: ``'separate'``
(SurroundDepth): the temporal sources compete in one per-pixel minimum
(``loss_photometric``) and the cross-camera ones form a term of their own
(``loss_spatial``: their per-pixel minimum, plain photometric error, no
automasking, counted only where a neighbour sees the pixel, times
``spatial_weight``), which always pulls towards the metric scale;
``'min'`` (FSM): all sources in one minimum, where a spatial pixel that
gets worse at a wrong scale simply loses to a temporal candidate. All
terms compare the un-augmented ``imgs_raw``.
"""
from typing import Dict, List, Optional, Sequence, Union

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .geometry import depth_to_disp, disp_to_depth, inverse, warp_sources
from .losses import AdaptivePhotometricLoss, PhotometricLoss
from .losses.depth_consistency import ring_pairs

SOURCES = ('temporal', 'spatial', 'spatio_temporal')
SPATIAL_MODES = ('separate', 'min')
MOTION_SOURCES = ('pose_net', 'ego_pose')


def check_options(sources: Sequence[str], motion_source: str,
                  spatial_mode: Optional[str], spatial_weight: float,
                  focal_scale: Optional[float]) -> None:
    """Refuse sources, motions, a spatial mode or a focal option that
    cannot work.

    Args:
        sources (Sequence[str]): A non-empty subset of :data:`SOURCES`.
        motion_source (str): One of :data:`MOTION_SOURCES`.
        spatial_mode (str, optional): One of :data:`SPATIAL_MODES`, None
            exactly when ``sources`` has no cross-camera source.
        spatial_weight (float): Weight of ``loss_spatial``, > 0 with
            ``spatial_mode='separate'``.
        focal_scale (float, optional): Reference focal length, > 0.

    Raises:
        ValueError: Naming the option and what it needs.
    """
    sources = tuple(sources)
    if set(sources) - set(SOURCES) or not sources:
        raise ValueError(f'BEVScope: sources must be a non-empty subset '
                         f'of {SOURCES}, got {sources}')
    if motion_source not in MOTION_SOURCES:
        raise ValueError(f"BEVScope: motion_source must be 'pose_net' or "
                         f"'ego_pose', got {motion_source!r}")
    cross = {'spatial', 'spatio_temporal'} & set(sources)
    if spatial_mode is None and cross:
        raise ValueError(f'BEVScope: sources={sources} have '
                         f'cross-camera views; set spatial_mode to one '
                         f'of {SPATIAL_MODES}')
    if spatial_mode is not None:
        if spatial_mode not in SPATIAL_MODES:
            raise ValueError(f'BEVScope: spatial_mode must be one of '
                             f'{SPATIAL_MODES} or None, got '
                             f'{spatial_mode!r}')
        if not cross:
            raise ValueError(f'BEVScope: spatial_mode={spatial_mode!r} '
                             f'needs a spatial or spatio_temporal source, '
                             f'sources={sources}; set spatial_mode=None')
    if spatial_mode == 'separate' and not spatial_weight > 0:
        raise ValueError(f'BEVScope: spatial_weight must be > 0 with '
                         f"spatial_mode='separate', got {spatial_weight}")
    if focal_scale is not None and not focal_scale > 0:
        raise ValueError(f'BEVScope: focal_scale must be > 0 (pixels) or '
                         f'None, got {focal_scale}')


def check_photometric_loss(loss: nn.Module, sources: Sequence[str]) -> None:
    """Refuse the adaptive weight (Eq. 7) without a same-camera source.

    Args:
        loss (nn.Module): The main photometric loss.
        sources (Sequence[str]): The photometric sources.
    """
    if (isinstance(loss, AdaptivePhotometricLoss)
            and not {'temporal', 'spatio_temporal'} & set(sources)):
        raise ValueError(f'BEVScope: AdaptivePhotometricLoss weighs by '
                         f"the SSIM of the same camera's adjacent frames "
                         f'(Eq. 7); sources={tuple(sources)} have none')


def spatial_loss_like(loss: nn.Module, weight: float) -> PhotometricLoss:
    """SurroundDepth's spatial loss: the plain error of the main loss.

    Args:
        loss (nn.Module): The main (Adaptive)PhotometricLoss.
        weight (float): ``spatial_weight``.

    Returns:
        PhotometricLoss: Same ``alpha`` and kernel, no automasking.
    """
    return PhotometricLoss(
        alpha=loss.alpha,
        automask=False,
        loss_weight=weight,
        cpu_kernel=loss.cpu_kernel)


def focal_factor(cam2img: Tensor, focal_scale: float) -> Tensor:
    """``fx / focal_scale`` of every camera.

    Args:
        cam2img (Tensor): (B, N, 4, 4) intrinsics at the network input.
        focal_scale (float): Reference focal length, pixels.

    Returns:
        Tensor: (B, N).
    """
    return cam2img[..., 0, 0] / focal_scale


def to_depth(disp: Tensor,
             cam2img: Tensor,
             min_depth: float,
             max_depth: float,
             focal_scale: Optional[float] = None) -> Tensor:
    """Metric depth of the sigmoid disparity of every camera.

    Args:
        disp (Tensor): (B, N, 1, H, W) disparity in [0, 1].
        cam2img (Tensor): (B, N, 4, 4) intrinsics of the target frame at
            the network input.
        min_depth (float): Depth of disparity 1.
        max_depth (float): Depth of disparity 0.
        focal_scale (float, optional): Reference focal length of
            focal-normalised depth. Defaults to None (metric).

    Returns:
        Tensor: (B, N, 1, H, W) depth in metres; times ``fx /
        focal_scale`` with focal normalisation.
    """
    depth = disp_to_depth(disp, min_depth, max_depth).depth
    if focal_scale is None:
        return depth
    return depth * focal_factor(cam2img, focal_scale)[..., None, None, None]


def to_disp(depth: Tensor,
            cam2img: Tensor,
            min_depth: float,
            max_depth: float,
            focal_scale: Optional[float] = None) -> Tensor:
    """The sigmoid disparity whose metric depth is ``depth``.

    The inverse of :func:`to_depth`, clamped to the depth range.

    Args:
        depth (Tensor): (B, N, 1, H, W) metric depth.
        cam2img (Tensor): (B, N, 4, 4) intrinsics at the network input.
        min_depth (float): Depth of disparity 1.
        max_depth (float): Depth of disparity 0.
        focal_scale (float, optional): As in :func:`to_depth`.

    Returns:
        Tensor: (B, N, 1, H, W) disparity in [0, 1].
    """
    if focal_scale is not None:
        depth = depth / focal_factor(cam2img, focal_scale)[..., None, None,
                                                           None]
    return depth_to_disp(
        depth.clamp(min_depth, max_depth), min_depth, max_depth)


def depth_cap(cam2img: Tensor,
              max_depth: float,
              focal_scale: Optional[float] = None) -> Union[float, Tensor]:
    """The metric depth of disparity 0 (the sky) of every camera.

    Args:
        cam2img (Tensor): (B, N, 4, 4) intrinsics at the network input.
        max_depth (float): Depth of disparity 0.
        focal_scale (float, optional): As in :func:`to_depth`.

    Returns:
        float or Tensor: ``max_depth``, or (B, N) with focal normalisation.
    """
    if focal_scale is None:
        return max_depth
    return max_depth * focal_factor(cam2img, focal_scale)


def ego_motion(inputs: dict, t: int) -> Tensor:
    """Each camera's motion to frame index t from the recorded poses.

    ``T_src_from_tgt = inv(ego2global_t cam2ego_t) ego2global_0
    cam2ego_0``, every frame with its own ego pose (nuScenes' cameras
    fire at different times). Exact where the scene is static.

    Args:
        inputs (dict): Preprocessed inputs.
        t (int): Index of the source frame on the T axis.

    Returns:
        Tensor: (B, N, 4, 4) ``T_src_from_tgt``.
    """
    cam2global = inputs['ego2global'] @ inputs['cam2ego']
    return inverse(cam2global[:, :, t]) @ cam2global[:, :, 0]


def ring_neighbours(cam2ego: Tensor) -> List[List[int]]:
    """Ring neighbours of every camera.

    Args:
        cam2ego (Tensor): (N, 4, 4) camera -> ego of one sample.

    Returns:
        list[list[int]]: The neighbours of each camera (none for N = 1).
    """
    nbrs = [[] for _ in range(cam2ego.shape[0])]
    for i, j in ring_pairs(cam2ego):
        nbrs[i].append(j)
        nbrs[j].append(i)
    return nbrs


def photo_sources(inputs: dict, frame_ids: Sequence[int],
                  motions: Dict[int, Tensor], sources: Sequence[str]) -> dict:
    """Source images, intrinsics and ``T_src_from_tgt`` of every view.

    The ring neighbours come from the first sample's rig.

    Args:
        inputs (dict): Preprocessed inputs.
        frame_ids (Sequence[int]): Frame ids of the T axis (for the error
            message).
        motions (dict[int, Tensor]): ``T_src_from_tgt`` of each camera to
            frame index t, (B, N, 4, 4); empty without temporal sources.
        sources (Sequence[str]): A subset of :data:`SOURCES`.

    Returns:
        dict: ``img`` raw sources (B, N, S, 3, H, W), ``K`` (B, N, S, 4,
        4), ``T`` (B, N, S, 4, 4), ``identity`` the unwarped temporal
        sources (B, N, S_t, 3, H, W) or None without temporal ones, and
        ``frames`` (list[int], S): the index in ``identity`` of each
        source of the same camera, -1 for another camera's view (the
        temporal sources come first).
    """
    raw, K = inputs['imgs_raw'], inputs['cam2img']
    imgs, Ks, Ts, frames = [], [], [], []
    temporal = list(motions)
    if 'temporal' in sources:
        for k, t in enumerate(temporal):
            imgs.append(raw[:, :, t])
            Ks.append(K[:, :, t])
            Ts.append(motions[t])
            frames.append(k)
    if {'spatial', 'spatio_temporal'} & set(sources):
        cam2global = inputs['ego2global'][:, :, 0] @ \
            inputs['cam2ego'][:, :, 0]
        nbrs = ring_neighbours(inputs['cam2ego'][0, :, 0])
        for k in range(max(len(v) for v in nbrs)):
            idx = torch.tensor(
                [v[k % len(v)] if v else i for i, v in enumerate(nbrs)],
                device=raw.device)
            # camera i at t -> neighbour j at t
            T_sp = inverse(cam2global[:, idx]) @ cam2global
            if 'spatial' in sources:
                imgs.append(raw[:, idx, 0])
                Ks.append(K[:, idx, 0])
                Ts.append(T_sp)
                frames.append(-1)
            if 'spatio_temporal' in sources:
                for t in temporal:
                    imgs.append(raw[:, idx, t])
                    Ks.append(K[:, idx, t])
                    Ts.append(motions[t][:, idx] @ T_sp)
                    frames.append(-1)
    if not imgs:
        raise ValueError(f'BEVScope: no photometric source view for '
                         f'sources={tuple(sources)} and frame_ids '
                         f'{list(frame_ids)} with {raw.shape[1]} cameras')
    identity = None
    if temporal:
        identity = torch.stack([raw[:, :, t] for t in temporal], dim=2)
    return dict(
        img=torch.stack(imgs, 2),
        K=torch.stack(Ks, 2),
        T=torch.stack(Ts, 2),
        identity=identity,
        frames=frames)


def upsample(disps: List[Tensor], size: Sequence[int]) -> List[Tensor]:
    """Every scale's disparity at the input size (bilinear).

    Args:
        disps (list[Tensor]): Per scale (B, N, 1, H_s, W_s).
        size (Sequence[int]): ``(H, W)``.

    Returns:
        list[Tensor]: Per scale (B, N, 1, H, W).
    """
    out = []
    for disp in disps:
        b, n = disp.shape[:2]
        out.append(
            F.interpolate(
                disp.flatten(0, 1),
                tuple(size),
                mode='bilinear',
                align_corners=False).view(b, n, 1, *size))
    return out


def synthesise(src: dict, depths: List[Tensor],
               cam2img: Tensor) -> Dict[str, List[Tensor]]:
    """Every source seen from its target, once per depth map.

    The target's pixels are lifted once for all its S sources.

    Args:
        src (dict): :func:`photo_sources`.
        depths (list[Tensor]): Per scale (B, N, 1, H, W) target depth in
            metres at the input size.
        cam2img (Tensor): (B, N, 4, 4) intrinsics of the target frame.

    Returns:
        dict: ``img``, per scale (B * N, S, 3, H, W) warped sources, and
        ``valid``, per scale (B * N, S, 1, H, W) bool.
    """
    warped, valid = [], []
    for depth in depths:
        out = warp_sources(src['img'].flatten(0, 1), depth.flatten(0, 1),
                           cam2img.flatten(0, 1), src['K'].flatten(0, 1),
                           src['T'].flatten(0, 1))
        warped.append(out['img'])
        valid.append(out['valid'])
    return dict(img=warped, valid=valid)


def photometric_term(loss: nn.Module, target: Tensor, warped: List[Tensor],
                     valid: List[Tensor], identity: Optional[Tensor],
                     frames: List[int]) -> Tensor:
    """One per-pixel minimum of the photometric ``loss``.

    Args:
        loss (nn.Module): (Adaptive)PhotometricLoss.
        target (Tensor): (M, 3, H, W) raw targets, M = B * N.
        warped (list[Tensor]): Per scale (M, S, 3, H, W).
        valid (list[Tensor]): Per scale (M, S, 1, H, W) bool.
        identity (Tensor, optional): (M, S_t, 3, H, W) raw adjacent
            frames of the same camera.
        frames (list[int]): The adjacent frame of each source, -1 for
            another camera's view.

    Returns:
        Tensor: Scalar loss.
    """
    kwargs = dict(identity=identity, valid=valid)
    if isinstance(loss, AdaptivePhotometricLoss):
        kwargs['source_frames'] = frames
    return loss(target, warped, **kwargs)


def photometric_terms(target: Tensor, views: Dict[str, List[Tensor]],
                      src: dict, photometric_loss: nn.Module,
                      spatial_loss: Optional[nn.Module],
                      spatial_mode: Optional[str]) -> Dict[str, Tensor]:
    """Multi-scale photometric terms at input resolution.

    Args:
        target (Tensor): (B, N, 3, H, W) raw target images.
        views (dict): :func:`synthesise` of ``src``.
        src (dict): :func:`photo_sources`.
        photometric_loss (nn.Module): The main (Adaptive)PhotometricLoss.
        spatial_loss (nn.Module, optional): The cross-camera term's loss
            (:func:`spatial_loss_like`), used with ``'separate'``.
        spatial_mode (str, optional): See the module docstring.

    Returns:
        dict[str, Tensor]: ``loss_photometric`` (the temporal minimum,
        with ``spatial_mode='min'`` every source) and, with
        ``spatial_mode='separate'`` and cross-camera sources,
        ``loss_spatial``.
    """
    s = src['img'].shape[2]
    warped, valid = views['img'], views['valid']
    target = target.flatten(0, 1)
    identity = src['identity']
    if identity is not None:
        identity = identity.flatten(0, 1)
    frames = src['frames']
    if spatial_mode == 'separate':
        # the same camera's sources come first; split, not sliced, so
        # the backward concatenates the two gradients instead of
        # scattering each into a zero-filled copy of the whole
        own = sum(f >= 0 for f in frames)
        parts = [own, s - own]
        warped = [x.split(parts, 1) for x in warped]
        valid = [v.split(parts, 1) for v in valid]
        losses = {}
        if own:
            losses['loss_photometric'] = photometric_term(
                photometric_loss, target, [x[0] for x in warped],
                [v[0] for v in valid], identity, frames[:own])
        if own < s:
            losses['loss_spatial'] = spatial_loss(target,
                                                  [x[1] for x in warped],
                                                  [v[1] for v in valid])
        return losses
    return dict(
        loss_photometric=photometric_term(photometric_loss, target, warped,
                                          valid, identity, frames))


def smoothness(loss: nn.Module, raw: Tensor, disps: List[Tensor]) -> Tensor:
    """Edge-aware smoothness, scale s weighted by 1 / 2**s, mean.

    Args:
        loss (nn.Module): SmoothnessLoss.
        raw (Tensor): (B, N, 3, H, W) raw target images.
        disps (list[Tensor]): Per scale (B, N, 1, H_s, W_s).

    Returns:
        Tensor: Scalar loss.
    """
    losses = []
    for s, disp in enumerate(disps):
        img = raw.flatten(0, 1)
        if s:
            img = F.interpolate(img, disp.shape[-2:], mode='area')
        losses.append(loss(disp.flatten(0, 1), img) / 2**s)
    return torch.stack(losses).mean()


def pose_consistency(loss: nn.Module, motions: Dict[int, Tensor],
                     cam2ego: Tensor) -> Tensor:
    """PoseConsistencyLoss of every frame's motions, mean over frames.

    Args:
        loss (nn.Module): PoseConsistencyLoss.
        motions (dict[int, Tensor]): ``T_src_from_tgt`` per frame index,
            (B, N, 4, 4); not empty.
        cam2ego (Tensor): (B, N, 4, 4) of the target frame.

    Returns:
        Tensor: Scalar loss.
    """
    return torch.stack([loss(m, cam2ego) for m in motions.values()]).mean()


def depth_consistency(loss: nn.Module, depth: Tensor, inputs: dict,
                      max_depth: Union[float, Tensor]) -> Tensor:
    """DepthConsistencyLoss between ring neighbours of the target frame.

    Args:
        loss (nn.Module): DepthConsistencyLoss.
        depth (Tensor): (B, N, 1, H, W) metric depth of the target frame.
        inputs (dict): Preprocessed inputs (the target frame's poses).
        max_depth (float or Tensor): The depth cap (:func:`depth_cap`);
            pixels at it are left out.

    Returns:
        Tensor: Scalar loss.
    """
    return loss(
        depth,
        inputs['cam2img'][:, :, 0],
        inputs['cam2ego'][:, :, 0],
        ego2global=inputs['ego2global'][:, :, 0],
        max_depth=max_depth)
