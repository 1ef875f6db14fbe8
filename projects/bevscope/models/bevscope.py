"""BEVScope: self-supervised surround-view depth with BEV features.

The detector ties the parts together (docs/design.md "Data flow"): a
shared ResNet reads every camera of the target frame (its stem feature at
stride 2 and four stages), an FPN neck feeds the BEV encoder,
:class:`ScopeHead` fuses the image features with the BEV and decodes
disparity at four scales, the
pose network predicts each camera's motion to the adjacent frames, and the
photometric, smoothness, pose- and depth-consistency losses supervise it.
"""
import logging
from collections import OrderedDict
from typing import Dict, List, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from mmdet3d.models.detectors import Base3DDetector
from mmdet3d.registry import MODELS
from mmdet3d.structures import LiDARInstance3DBoxes
from mmdet3d.structures.det3d_data_sample import SampleList
from mmdet3d.utils import ConfigType, OptConfigType, OptMultiConfig
from mmengine.dist import all_reduce, is_distributed
from mmengine.logging import print_log
from mmengine.structures import InstanceData, PixelData
from torch import Tensor, nn

from ..datasets import SurroundDepthDataset, is_swap_frame
from .bev_encoders.base import BaseBEVEncoder, eval_mode
from .dense_heads import (check_det_classes, det_loss_terms, det_neck_grid,
                          fit_det_head)
from .geometry import (depth_to_disp, disp_to_depth, inverse, no_autocast,
                       warp_sources)
from .losses import AdaptivePhotometricLoss, PhotometricLoss
from .losses.depth_consistency import ring_pairs

SOURCES = ('temporal', 'spatial', 'spatio_temporal')
SPATIAL_MODES = ('separate', 'min')
#: Inputs with a T axis (B, N, T, ...), one entry per ``frame_ids`` entry.
FRAME_KEYS = ('imgs', 'imgs_raw', 'cam2img', 'cam2ego', 'ego2global')


@MODELS.register_module()
class BEVScope(Base3DDetector):
    """Self-supervised surround-view depth estimation with BEV fusion.

    Inputs come from ``SurroundDepthDataPreprocessor``: ``imgs`` and
    ``imgs_raw`` (B, N, T, 3, H, W), ``cam2img``/``cam2ego``/``ego2global``
    (B, N, T, 4, 4) per frame, ``lidar2img`` (B, N, 4, 4), ``lidar2ego`` and
    ``lidar_ego2global`` (B, 4, 4). Index 0 of T is the target frame; the
    data samples' ``frame_ids`` name the others. A history frame for the
    temporal BEV, when the dataset loads one (``history_frame``), is the
    last index of T and is named by a string at the end of ``frame_ids``
    (e.g. ``[0, -1, 1, 'prev_keyframe']``); the losses never see it.
    A partner sample's frames (``SurroundDepthDataset(bev_swap_seed=...)``,
    for ``swap_bev``) come after all others, named ``'swap'`` and
    ``'swap_<history>'``, with ``swap_lidar2img``, ``swap_lidar2ego`` and
    ``swap_lidar_ego2global`` in the inputs.

    BEV encoder: any :class:`BaseBEVEncoder`; the model relies only on its
    contract. An encoder that ``uses_history`` (BEVFormer, BEVDet4D) gets
    the ``state`` of the history frame with ``curr2prev`` when the batch
    has a history frame and ``temporal_bev``: built from the history images
    without gradient and with backbone, neck and encoder in eval mode, in
    the LiDAR frame placed at the ego pose of camera 0's history frame.
    Nothing is kept between batches in training (so ``--resume`` continues
    exactly and samples are independent). In evaluation, with
    ``history_cache`` and the previous keyframe as history, the state of
    each sample is kept for the next one: when a sample's predecessor in
    its scene (same ``scene_token``, ``frame_idx - 1``) was the last batch
    seen, its state is reused instead of running backbone and encoder on
    the history images (BEVFormer's ``prev_frame_info``); at a scene start,
    after a gap or out of order, the state is computed. ``train()`` clears
    it. With BEVFormer the reused state is the BEV that itself saw its
    history (recursive, as BEVFormer's test), the computed one saw none (as
    in training); with BEVDet4D the two are the same pooled map, placed
    at camera 0's ego pose of the history frame (computed) or at the
    LiDAR's of that keyframe (cached): the same grid where the two share
    an ego pose.

    Photometric sources (``sources``): ``temporal`` (the adjacent frames of
    the same camera, predicted motion), ``spatial`` (the two ring neighbours
    at t, known extrinsics and per-camera ego poses: metric scale) and
    ``spatio_temporal`` (ring neighbours at t +- 1, predicted motion of the
    neighbour composed with the extrinsics). Warped pixels outside a source
    image never win; the unwarped temporal sources are the automasking
    candidates. ``spatial_mode`` says where the cross-camera sources go:
    ``'separate'`` (docs/design.md "Losses", SurroundDepth): the temporal
    sources compete in one per-pixel minimum (``loss_photometric``) and the
    cross-camera ones form a term of their own (``loss_spatial``: their
    per-pixel minimum, plain photometric error, no automasking, counted
    only where a neighbour sees the pixel, times ``spatial_weight``), which
    always pulls towards the metric scale; ``'min'`` (FSM): all sources in
    one minimum, where a spatial pixel that gets worse at a wrong scale
    simply loses to a temporal candidate. All losses compare the
    un-augmented ``imgs_raw``; the networks see ``imgs``.

    Focal-normalised depth (``focal_scale``, paper Sec. IV after Lee et al.
    and SurroundDepth): the network's depth is that of a camera of focal
    length ``focal_scale``; the metric depth, for the losses and the
    prediction alike, is it times ``fx / focal_scale`` with ``fx`` of each
    camera's ``cam2img`` at the network input, so one decoder serves
    cameras of different focal lengths (``min_depth``, ``max_depth`` and
    ``init_depth`` are then normalised depths).

    A non-finite loss term skips the update: a warning names the term(s)
    and every loss is replaced by a zero leaf tensor, so backward writes no
    gradient and the optimizer, which skips parameters without one, leaves
    weights and moments untouched. Under DDP the decision is all-reduced so
    every rank skips together.

    Args:
        backbone (dict): mmdet ResNet config (``type='mmdet.ResNet'``). Its
            stem output (stride 2) and all stages are used whatever its
            ``out_indices``.
        depth_head (dict): :class:`ScopeHead` config. ``in_channels``,
            ``num_cams``, ``use_bev``, ``bev_channels``, ``bev_shape`` and
            ``bev_range`` are filled in from the backbone, ``cam_names`` and
            the BEV encoder.
        pose_net (dict): :class:`SurroundPoseNet` config.
        photometric_loss (dict): (Adaptive)PhotometricLoss config.
        smooth_loss (dict): SmoothnessLoss config.
        cam_names (Sequence[str]): Camera order the model is built for;
            every batch must have exactly these cameras in this order.
        img_neck (dict, optional): Neck between backbone stages and BEV
            encoder, e.g. ``mmdet.FPN``; ``in_channels`` is filled in from
            the backbone. Defaults to None.
        bev_encoder (dict, optional): BEV encoder config (a
            :class:`BaseBEVEncoder`); None gives the camera-only ablation.
            Its ``in_channels`` and ``num_levels`` must match the neck's
            outputs (checked at build). Defaults to None.
        pose_loss (dict, optional): PoseConsistencyLoss config.
            Defaults to None.
        depth_cons_loss (dict, optional): DepthConsistencyLoss config.
            Defaults to None.
        sources (Sequence[str]): Photometric sources, a subset of
            ``('temporal', 'spatial', 'spatio_temporal')``.
            Defaults to ('temporal', 'spatial').
        spatial_mode (str, optional): ``'separate'`` or ``'min'`` (see
            above); None when ``sources`` has no cross-camera source.
            Defaults to 'separate'.
        spatial_weight (float): Weight of ``loss_spatial`` with
            ``spatial_mode='separate'`` (SurroundDepth: 0.06).
            Defaults to 0.06.
        temporal_bev (bool): Give an encoder that ``uses_history`` the
            history frame's state when the batch has a history frame;
            False builds every BEV from the target frame alone (ablation).
            Defaults to True.
        zero_bev (bool): Feed ScopeHead a zero BEV: the BEV tokens are the
            embedding's bias and position alone and carry no information,
            with the same parameters and cost (the control that isolates
            the BEV's effect). Defaults to False.
        swap_bev (bool): Feed ScopeHead the BEV of another sample, its
            partner, whose frames the dataset appends
            (``bev_swap_seed``): built by the same encoder from the
            partner's target images, its ``lidar2img`` and its history
            frame, while the features, the depth and a detection head use
            the sample's own. It gives a head that reads the BEV's content
            a wrong scene at the right statistics; a zeroed BEV only tests
            that some BEV is there (docs/design.md "The BEV must be
            read"). The partner's history state is computed from its
            history frame (as in training and at a cache miss): the
            test-time cache neither gives it nor keeps it, and keeps the
            sample's own states as without the swap. Test time only.
            Defaults to False.
        history_cache (bool): Reuse the previous keyframe's state in
            scene-ordered evaluation (see above). Defaults to True.
        min_depth (float): Depth of disparity 1, metres. Defaults to 0.1.
        max_depth (float): Depth of disparity 0, metres. Defaults to 80.0.
        init_depth (float, optional): Depth the untrained head predicts
            (sets ``depth_head.disp_init``). Defaults to None (sigmoid 0.5,
            about 2 * min_depth).
        focal_scale (float, optional): Reference focal length (pixels) of
            focal-normalised depth; SurroundDepth uses 500 at 352x640.
            Defaults to None (the network predicts metric depth).
        det_head (dict, optional): 3D detection head on the encoder's BEV,
            e.g. mmdet3d's ``CenterHead`` (joint detection); its
            ``in_channels`` and BEV grid (``train_cfg`` and ``bbox_coder``
            ``grid_size``, ``voxel_size``, ``point_cloud_range`` /
            ``pc_range``) are filled in from the encoder, and given ones
            must agree with it (see ``dense_heads/bev_det.py``).
            Defaults to None (depth only: nothing changes).
        det_neck (dict, optional): A neck between the BEV and ``det_head``
            that takes ``[bev]`` and returns one map, e.g. mmdet3d's
            ``SECONDFPN`` with ``upsample_strides=[s]`` for a heatmap
            ``s`` times finer than the BEV (the head's grid and
            ``in_channels`` are then the neck's output's, over the same
            ``pc_range``). Defaults to None (the head reads the BEV).
        det_loss_weight (float): Factor of every ``loss_det_*`` term.
            Defaults to 1.0.
        motion_source (str): Where the temporal sources' motions come from:
            ``'pose_net'`` (the paper: predicted, self-supervised) or
            ``'ego_pose'`` (the dataset's recorded ego poses composed with
            the extrinsics, :meth:`ego_motion`: odometry, for a user who
            has it and as the control that isolates the pose net). The pose
            net is still built, frozen, with ``'ego_pose'``.
            Defaults to 'pose_net'.
        train_depth (bool): Compute the depth losses; False with a
            ``det_head`` trains detection alone (the control of joint
            training), with depth head and pose net frozen
            (``requires_grad`` False: no loss reaches them, and a
            distributed training needs a gradient for every trainable
            parameter). Defaults to True.
        data_preprocessor (dict, optional): Data preprocessor config.
        init_cfg (dict or list[dict], optional): Initialization config.
    """

    def __init__(self,
                 backbone: ConfigType,
                 depth_head: ConfigType,
                 pose_net: ConfigType,
                 photometric_loss: ConfigType,
                 smooth_loss: ConfigType,
                 cam_names: Sequence[str],
                 img_neck: OptConfigType = None,
                 bev_encoder: OptConfigType = None,
                 pose_loss: OptConfigType = None,
                 depth_cons_loss: OptConfigType = None,
                 sources: Sequence[str] = ('temporal', 'spatial'),
                 spatial_mode: Optional[str] = 'separate',
                 spatial_weight: float = 0.06,
                 temporal_bev: bool = True,
                 zero_bev: bool = False,
                 swap_bev: bool = False,
                 history_cache: bool = True,
                 min_depth: float = 0.1,
                 max_depth: float = 80.0,
                 init_depth: Optional[float] = None,
                 focal_scale: Optional[float] = None,
                 det_head: OptConfigType = None,
                 det_neck: OptConfigType = None,
                 det_loss_weight: float = 1.0,
                 motion_source: str = 'pose_net',
                 train_depth: bool = True,
                 data_preprocessor: OptConfigType = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(
            data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        unknown = set(sources) - set(SOURCES)
        if unknown or not sources:
            raise ValueError(f'BEVScope: sources must be a non-empty subset '
                             f'of {SOURCES}, got {tuple(sources)}')
        if motion_source not in ('pose_net', 'ego_pose'):
            raise ValueError(f"BEVScope: motion_source must be 'pose_net' or "
                             f"'ego_pose', got {motion_source!r}")
        self.motion_source = motion_source
        self.cam_names = list(cam_names)
        self.sources = tuple(sources)
        self.spatial_mode = spatial_mode
        self.spatial_weight = spatial_weight
        self._check_signal_options(focal_scale)
        self.focal_scale = focal_scale
        self.temporal_bev = temporal_bev
        self.zero_bev = zero_bev
        self.swap_bev = swap_bev
        if zero_bev and swap_bev:
            raise ValueError('BEVScope: zero_bev and swap_bev are two '
                             'controls; set one')
        self.history_cache = history_cache
        self._cache: Dict[Tuple[str, int], dict] = {}
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.backbone = MODELS.build(backbone)
        stem_channels, stage_channels = self._backbone_channels()
        if img_neck is not None and bev_encoder is None:
            raise ValueError('BEVScope: img_neck feeds the BEV encoder; set '
                             'it to None with bev_encoder=None')
        self.img_neck = None
        if img_neck is not None:
            self.img_neck = MODELS.build(
                dict(dict(in_channels=stage_channels), **img_neck))
        self.bev_encoder = None
        head = dict(
            in_channels=[stem_channels] + stage_channels,
            num_cams=len(self.cam_names),
            use_bev=bev_encoder is not None)
        if init_depth is not None:
            if not min_depth < init_depth < max_depth:
                raise ValueError(f'BEVScope: init_depth={init_depth} must lie '
                                 f'in ({min_depth}, {max_depth})')
            head['disp_init'] = float(
                depth_to_disp(torch.tensor(init_depth), min_depth, max_depth))
        if bev_encoder is not None:
            self.bev_encoder = MODELS.build(bev_encoder)
            self._check_encoder_fits(stage_channels)
            head.update(
                bev_channels=self.bev_encoder.out_channels,
                bev_shape=self.bev_encoder.bev_shape,
                bev_range=self.bev_encoder.pc_range)
        elif zero_bev or swap_bev:
            control = 'zero_bev' if zero_bev else 'swap_bev'
            raise ValueError(f'BEVScope: {control}=True replaces the BEV of '
                             f'a bev_encoder; none is given')
        if depth_head.get('use_bev', head['use_bev']) != head['use_bev']:
            raise ValueError('BEVScope: depth_head.use_bev must match whether '
                             'a bev_encoder is given (set bev_encoder=None '
                             'for camera-only fusion)')
        self.depth_head = MODELS.build(dict(head, **depth_head))
        self.pose_net = MODELS.build(pose_net)
        if motion_source == 'ego_pose':  # no gradient: frozen (and DDP-safe)
            self.pose_net.requires_grad_(False)
        self.photometric_loss = MODELS.build(photometric_loss)
        if (isinstance(self.photometric_loss, AdaptivePhotometricLoss)
                and not {'temporal', 'spatio_temporal'} & set(sources)):
            raise ValueError(f'BEVScope: AdaptivePhotometricLoss weighs by '
                             f"the SSIM of the same camera's adjacent frames "
                             f'(Eq. 7); sources={self.sources} have none')
        self.spatial_loss = None
        if spatial_mode == 'separate':
            # SurroundDepth's spatial loss: the plain error of the main loss
            self.spatial_loss = PhotometricLoss(
                alpha=self.photometric_loss.alpha,
                automask=False,
                loss_weight=spatial_weight,
                cpu_kernel=self.photometric_loss.cpu_kernel)
        self.smooth_loss = MODELS.build(smooth_loss)
        self.pose_loss = None if pose_loss is None else MODELS.build(pose_loss)
        self.depth_cons_loss = None if depth_cons_loss is None else \
            MODELS.build(depth_cons_loss)
        self._build_det_head(det_head, det_neck, det_loss_weight, train_depth)
        if not train_depth:
            self.depth_head.requires_grad_(False)
            self.pose_net.requires_grad_(False)

    # ------------------------------------------------------------------
    # features
    # ------------------------------------------------------------------
    def _check_encoder_fits(self, stage_channels: List[int]) -> None:
        """Raise unless the neck's outputs are what the encoder takes."""
        enc = self.bev_encoder
        if not isinstance(enc, BaseBEVEncoder):
            raise TypeError(f'BEVScope: bev_encoder must be a BaseBEVEncoder '
                            f'(the contract of models/bev_encoders/base.py), '
                            f'got {type(enc).__name__}')
        name = type(enc).__name__
        if self.img_neck is None:
            given, what = list(stage_channels), 'the backbone stages'
        else:
            neck = self.img_neck
            num = getattr(neck, 'num_outs', None)
            channels = getattr(neck, 'out_channels', None)
            if num is None or channels is None:
                raise TypeError(f'BEVScope: img_neck '
                                f'{type(neck).__name__} must state num_outs '
                                f'and out_channels (as mmdet.FPN)')
            given, what = [channels] * num, 'img_neck'
        if len(given) != enc.num_levels:
            raise ValueError(f'BEVScope: {what} give {len(given)} feature '
                             f'levels (img_neck.num_outs), {name} takes '
                             f'num_levels={enc.num_levels}')
        if any(c != enc.in_channels for c in given):
            raise ValueError(f'BEVScope: {what} give {given} channels '
                             f'(img_neck.out_channels), {name} takes '
                             f'in_channels={enc.in_channels}')

    def _backbone_channels(self) -> Tuple[int, List[int]]:
        """Channels of the stem and of each stage of the ResNet backbone."""
        bb = self.backbone
        if not all(
                hasattr(bb, a)
                for a in ('res_layers', 'maxpool', 'block', 'stem_channels')):
            raise TypeError(f'BEVScope needs an mmdet ResNet backbone (stem '
                            f'feature at stride 2), got {type(bb).__name__}')
        stages = [
            bb.base_channels * 2**i * bb.block.expansion
            for i in range(len(bb.res_layers))
        ]
        return bb.stem_channels, stages

    def _backbone_forward(self, x: Tensor) -> List[Tensor]:
        """Run the ResNet keeping the stem feature.

        Args:
            x (Tensor): Images, (M, 3, H, W).

        Returns:
            list[Tensor]: Stem feature (stride 2) and every stage output
            (strides 4..32), finest first.
        """
        bb = self.backbone
        if bb.deep_stem:
            x = bb.stem(x)
        else:
            x = bb.relu(bb.norm1(bb.conv1(x)))
        feats = [x]
        x = bb.maxpool(x)
        for name in bb.res_layers:
            x = getattr(bb, name)(x)
            feats.append(x)
        return feats

    def extract_feat(self, imgs: Tensor) -> Dict[str, List[Tensor]]:
        """Image features of one frame of every camera.

        Args:
            imgs (Tensor): Normalised images, (B, N, 3, H, W).

        Returns:
            dict: ``img_feats``: stem and stage features, each
            (B, N, C_k, H_k, W_k); ``mlvl_feats``: neck outputs for the BEV
            encoder, each (B, N, C, H_l, W_l) (empty without encoder).
        """
        b, n = imgs.shape[:2]
        feats = self._backbone_forward(imgs.flatten(0, 1))
        mlvl = []
        if self.bev_encoder is not None:
            mlvl = feats[1:]
            if self.img_neck is not None:
                mlvl = self.img_neck(mlvl)
        return dict(
            img_feats=[f.view(b, n, *f.shape[1:]) for f in feats],
            mlvl_feats=[f.view(b, n, *f.shape[1:]) for f in mlvl])

    def _history_state(self, inputs: dict, index: int) -> Dict[str, Tensor]:
        """State of the history frame, without gradient, in eval mode.

        The history "LiDAR" frame is the keyframe's LiDAR mounting placed
        at the ego pose of camera 0's history frame. Backbone, neck and
        encoder run in eval mode (no dropout, BatchNorm statistics neither
        used from the batch nor updated), their flags restored after.

        Args:
            inputs (dict): Preprocessed inputs (see class docstring).
            index (int): Index of the history frame on the T axis.

        Returns:
            dict[str, Tensor]: ``state`` (B, C_s, Hb, Wb) and
            ``lidar2global`` (B, 4, 4) of the history frame.
        """
        lidar2ego = inputs['lidar2ego']
        prev2global = inputs['ego2global'][:, 0, index] @ lidar2ego
        cam2global = inputs['ego2global'][:, :, index] @ \
            inputs['cam2ego'][:, :, index]
        lidar2img = inputs['cam2img'][:, :, index] @ inverse(cam2global) @ \
            prev2global[:, None]
        with torch.no_grad(), eval_mode(self.backbone, self.img_neck,
                                        self.bev_encoder):
            feats = self.extract_feat(inputs['imgs'][:, :, index])
            out = self.bev_encoder(feats['mlvl_feats'], lidar2img,
                                   tuple(inputs['imgs'].shape[-2:]))
        return dict(state=out['state'], lidar2global=prev2global)

    def _cache_keys(
            self, data_samples: Optional[SampleList]
    ) -> Optional[List[Tuple[str, int]]]:
        """``(scene_token, frame_idx)`` of each sample, where the cache may
        be used (evaluation, ``history_cache``, the previous keyframe as
        history, both keys known); else None."""
        if (self.training or not self.history_cache or not data_samples
                or self._history_name(data_samples) != 'prev_keyframe'):
            return None
        metas = [ds.metainfo for ds in data_samples]
        if not all('scene_token' in m and 'frame_idx' in m for m in metas):
            return None
        return [(m['scene_token'], int(m['frame_idx'])) for m in metas]

    def _history(self, inputs: dict, index: int,
                 data_samples: Optional[SampleList]) -> Dict[str, Tensor]:
        """History state and ``curr2prev`` of a batch, cached or computed.

        Args:
            inputs (dict): Preprocessed inputs.
            index (int): Index of the history frame on the T axis.
            data_samples (list[Det3DDataSample], optional): Give the scene
                and frame index for the test-time cache.

        Returns:
            dict[str, Tensor]: ``history`` (B, C_s, Hb, Wb) and
            ``curr2prev`` (B, 4, 4), current LiDAR frame -> the history's.
        """
        batch = inputs['imgs'].shape[0]
        keys = self._cache_keys(data_samples)
        hits = [None] * batch
        if keys is not None:
            hits = [self._cache.get((scene, idx - 1)) for scene, idx in keys]
        miss = [b for b, hit in enumerate(hits) if hit is None]
        states, prev2global = [None] * batch, [None] * batch
        if miss:
            sub = inputs if len(miss) == batch else {
                k: v[miss]
                for k, v in inputs.items() if isinstance(v, Tensor)
            }
            out = self._history_state(sub, index)
            for j, b in enumerate(miss):
                states[b] = out['state'][j]
                prev2global[b] = out['lidar2global'][j]
        for b, hit in enumerate(hits):
            if hit is not None:
                states[b], prev2global[b] = hit['state'], hit['lidar2global']
        curr2global = inputs['lidar_ego2global'] @ inputs['lidar2ego']
        return dict(
            history=torch.stack(states),
            curr2prev=inverse(torch.stack(prev2global)) @ curr2global)

    def extract_bev(
            self,
            inputs: dict,
            feats: Dict[str, List[Tensor]],
            frame_ids: Sequence[int],
            data_samples: Optional[SampleList] = None) -> Optional[Tensor]:
        """BEV feature of the target frame (None without encoder).

        Args:
            inputs (dict): Preprocessed inputs.
            feats (dict): :meth:`extract_feat` of the target frame.
            frame_ids (Sequence[int]): Frame ids of the photometric frames;
                an index of T beyond them is the history frame.
            data_samples (list[Det3DDataSample], optional): For the
                test-time history cache. Defaults to None.

        Returns:
            Tensor or None: (B, C, Hb, Wb) in the keyframe's LiDAR frame
            (see :class:`BaseBEVEncoder`).
        """
        encoder = self.bev_encoder
        if encoder is None:
            return None
        history = curr2prev = None
        index = len(frame_ids)
        if (encoder.uses_history and self.temporal_bev
                and inputs['imgs'].shape[2] > index):
            hist = self._history(inputs, index, data_samples)
            history, curr2prev = hist['history'], hist['curr2prev']
        out = encoder(feats['mlvl_feats'], inputs['lidar2img'],
                      tuple(inputs['imgs'].shape[-2:]), history, curr2prev)
        keys = self._cache_keys(data_samples)
        if keys is not None and out['state'] is not None:
            curr2global = inputs['lidar_ego2global'] @ inputs['lidar2ego']
            self._cache = {}
            for b, key in enumerate(keys):
                self._cache[key] = dict(
                    state=out['state'][b].detach(),
                    lidar2global=curr2global[b])
        return out['bev']

    def _predict_disp(
            self,
            inputs: dict,
            frame_ids: Sequence[int],
            data_samples: Optional[SampleList] = None) -> Dict[str, list]:
        """Disparity of every camera of the target frame, and the BEV.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame ids of the photometric frames
                (:meth:`_frame_ids`).
            data_samples (list[Det3DDataSample], optional): For the
                test-time history cache. Defaults to None.

        Returns:
            dict: ``disp``, list over scales of (B, N, 1, H_s, W_s), and
            ``bev`` the encoder's BEV feature (B, C, Hb, Wb) or None (for a
            detection head; the sample's own, not zeroed by ``zero_bev`` nor
            swapped by ``swap_bev``).
        """
        inputs, partner = self._split_partner(inputs, data_samples)
        feats = self.extract_feat(inputs['imgs'][:, :, 0])
        bev = self.extract_bev(inputs, feats, frame_ids, data_samples)
        head_bev = bev
        if self.zero_bev:
            head_bev = bev * 0
        elif self.swap_bev:
            head_bev = self.partner_bev(partner)
        out = self.depth_head(
            feats['img_feats'], head_bev, lidar2img=inputs['lidar2img'])
        out['bev'] = bev
        return out

    def _split_partner(
            self, inputs: dict,
            data_samples: Optional[SampleList]) -> Tuple[dict, Optional[dict]]:
        """Take a partner sample's frames off the inputs.

        Args:
            inputs (dict): Preprocessed inputs, a partner's frames (if any)
                last on the T axis.
            data_samples (list[Det3DDataSample], optional): Name the frames.

        Returns:
            tuple[dict, dict | None]: The inputs without the partner's
            frames, and the partner's inputs (its frames on T, target
            first; its ``lidar2img``, ``lidar2ego``, ``lidar_ego2global``),
            or None where the batch has none.
        """
        ids = list(data_samples[0].metainfo.get('frame_ids', [0])) \
            if data_samples else [0]
        first = next((t for t, f in enumerate(ids) if is_swap_frame(f)), None)
        if first is None:
            if self.swap_bev:
                raise ValueError(
                    "BEVScope: swap_bev=True needs each sample's partner "
                    'frames; set bev_swap_seed in the test dataset (configs/'
                    'bevscope_bevformer_synthetic_swap-bev.py)')
            return inputs, None
        own, partner = {}, {}
        for key, value in inputs.items():
            if key.startswith('swap_'):
                partner[key[len('swap_'):]] = value
            elif key in FRAME_KEYS:
                own[key] = value[:, :, :first]
                partner[key] = value[:, :, first:]
            else:
                own[key] = value
        return own, partner

    def partner_bev(self, partner: dict) -> Tensor:
        """BEV of a partner sample from its own frames (``swap_bev``).

        The same computation as the partner's own BEV with its history
        computed, not cached (``data_samples`` is not given).

        Args:
            partner (dict): :meth:`_split_partner`'s partner inputs.

        Returns:
            Tensor: (B, C, Hb, Wb) in the partner's LiDAR frame.
        """
        feats = self.extract_feat(partner['imgs'][:, :, 0])
        return self.extract_bev(partner, feats, [0])

    def train(self, mode: bool = True) -> 'BEVScope':
        """Set the mode; forget the test-time history cache."""
        self._cache = {}
        return super().train(mode)

    # ------------------------------------------------------------------
    # input checks
    # ------------------------------------------------------------------
    @staticmethod
    def _history_name(data_samples: Optional[SampleList]) -> Optional[str]:
        """The history frame named at the end of ``frame_ids``, or None."""
        if not data_samples:
            return None
        ids = [
            f for f in data_samples[0].metainfo.get('frame_ids', [0])
            if not is_swap_frame(f)
        ]
        return ids[-1] if ids and isinstance(ids[-1], str) else None

    def _frame_ids(self, inputs: dict,
                   data_samples: Optional[SampleList]) -> List[int]:
        """Check the batch against the config; return its frame ids.

        Returns:
            list[int]: The photometric frames' ids (target first); a
            history frame named at the end of ``frame_ids`` is left out
            (it is the last index of T).
        """
        imgs = inputs.get('imgs')
        if imgs is None or imgs.dim() != 6:
            shape = None if imgs is None else tuple(imgs.shape)
            raise ValueError(f"BEVScope: inputs['imgs'] must be "
                             f'(B, N, T, 3, H, W), got {shape}')
        n, t, _, h, w = imgs.shape[1:]
        if n != len(self.cam_names):
            raise ValueError(f'BEVScope: the batch has {n} cameras, the '
                             f'model is configured for {len(self.cam_names)} '
                             f'(cam_names={self.cam_names})')
        if h % 32 or w % 32:
            raise ValueError(f'BEVScope: image size {(h, w)} must be '
                             'divisible by 32')
        if not data_samples:
            if t != 1:
                raise ValueError('BEVScope: a batch of several frames needs '
                                 'data_samples with frame_ids')
            return [0]
        metas = [ds.metainfo for ds in data_samples]
        for meta in metas:
            names = list(meta.get('cam_names', self.cam_names))
            if names != self.cam_names:
                raise ValueError(f'BEVScope: sample {meta.get("token")} has '
                                 f'cameras {names}, the model is configured '
                                 f'for {self.cam_names}')
            given = list(meta.get('frame_ids', [0]))
            if given != list(metas[0].get('frame_ids', [0])):
                raise ValueError('BEVScope: samples of one batch have '
                                 'different frame_ids')
        history = self._history_name(data_samples)
        own = [f for f in given if not is_swap_frame(f)]
        ids = [int(f) for f in own[:len(own) - (history is not None)]]
        if (len(given) != t or not ids or ids[0] != 0
                or own != given[:len(own)]):
            raise ValueError(f'BEVScope: frame_ids {given} must start with '
                             f'the target 0 and match the {t} frames of '
                             f'imgs (a history frame last, then a '
                             f"partner's frames)")
        return ids

    # ------------------------------------------------------------------
    # losses
    # ------------------------------------------------------------------
    def _check_signal_options(self, focal_scale: Optional[float]) -> None:
        """Refuse a spatial mode or focal option the model cannot use."""
        cross = {'spatial', 'spatio_temporal'} & set(self.sources)
        if self.spatial_mode is None and cross:
            raise ValueError(f'BEVScope: sources={self.sources} have '
                             f'cross-camera views; set spatial_mode to one '
                             f'of {SPATIAL_MODES}')
        if self.spatial_mode is not None:
            if self.spatial_mode not in SPATIAL_MODES:
                raise ValueError(f'BEVScope: spatial_mode must be one of '
                                 f'{SPATIAL_MODES} or None, got '
                                 f'{self.spatial_mode!r}')
            if not cross:
                raise ValueError(f'BEVScope: spatial_mode='
                                 f'{self.spatial_mode!r} needs a spatial or '
                                 f'spatio_temporal source, sources='
                                 f'{self.sources}; set spatial_mode=None')
        if self.spatial_mode == 'separate' and not self.spatial_weight > 0:
            raise ValueError(f'BEVScope: spatial_weight must be > 0 with '
                             f"spatial_mode='separate', got "
                             f'{self.spatial_weight}')
        if focal_scale is not None and not focal_scale > 0:
            raise ValueError(f'BEVScope: focal_scale must be > 0 (pixels) or '
                             f'None, got {focal_scale}')

    def _to_depth(self, disp: Tensor, cam2img: Tensor) -> Tensor:
        """Metric depth of the sigmoid disparity of every camera.

        Args:
            disp (Tensor): (B, N, 1, H, W) disparity in [0, 1].
            cam2img (Tensor): (B, N, 4, 4) intrinsics of the target frame at
                the network input.

        Returns:
            Tensor: (B, N, 1, H, W) depth in metres; times ``fx /
            focal_scale`` with focal normalisation.
        """
        depth = disp_to_depth(disp, self.min_depth, self.max_depth).depth
        if self.focal_scale is None:
            return depth
        return depth * self._focal_factor(cam2img)[..., None, None, None]

    def _focal_factor(self, cam2img: Tensor) -> Tensor:
        """``fx / focal_scale`` of every camera, (B, N)."""
        return cam2img[..., 0, 0] / self.focal_scale

    def _neighbours(self, cam2ego: Tensor) -> List[List[int]]:
        """Ring neighbours of every camera, from the first sample's rig."""
        nbrs = [[] for _ in range(cam2ego.shape[0])]
        for i, j in ring_pairs(cam2ego):
            nbrs[i].append(j)
            nbrs[j].append(i)
        return nbrs

    def _photo_sources(self, inputs: dict, frame_ids: Sequence[int],
                       motions: Dict[int, Tensor]) -> Dict[str, Tensor]:
        """Source images, intrinsics and ``T_src_from_tgt`` of every view.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame ids of the T axis.
            motions (dict[int, Tensor]): Predicted ``T_src_from_tgt`` of each
                camera to frame index t, (B, N, 4, 4); empty without
                temporal sources.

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
        if 'temporal' in self.sources:
            for k, t in enumerate(temporal):
                imgs.append(raw[:, :, t])
                Ks.append(K[:, :, t])
                Ts.append(motions[t])
                frames.append(k)
        if {'spatial', 'spatio_temporal'} & set(self.sources):
            cam2global = inputs['ego2global'][:, :, 0] @ \
                inputs['cam2ego'][:, :, 0]
            nbrs = self._neighbours(inputs['cam2ego'][0, :, 0])
            for k in range(max(len(v) for v in nbrs)):
                idx = torch.tensor(
                    [v[k % len(v)] if v else i for i, v in enumerate(nbrs)],
                    device=raw.device)
                # camera i at t -> neighbour j at t
                T_sp = inverse(cam2global[:, idx]) @ cam2global
                if 'spatial' in self.sources:
                    imgs.append(raw[:, idx, 0])
                    Ks.append(K[:, idx, 0])
                    Ts.append(T_sp)
                    frames.append(-1)
                if 'spatio_temporal' in self.sources:
                    for t in temporal:
                        imgs.append(raw[:, idx, t])
                        Ks.append(K[:, idx, t])
                        Ts.append(motions[t][:, idx] @ T_sp)
                        frames.append(-1)
        if not imgs:
            raise ValueError(f'BEVScope: no photometric source view for '
                             f'sources={self.sources} and frame_ids '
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

    def _photometric(self, inputs: dict, disps: List[Tensor],
                     src: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """Multi-scale photometric terms at input resolution.

        Args:
            inputs (dict): Preprocessed inputs.
            disps (list[Tensor]): Disparity per scale, (B, N, 1, H_s, W_s).
            src (dict): :meth:`_photo_sources`.

        Returns:
            dict[str, Tensor]: ``loss_photometric`` (the temporal minimum,
            with ``spatial_mode='min'`` every source) and, with
            ``spatial_mode='separate'`` and cross-camera sources,
            ``loss_spatial``.
        """
        raw = inputs['imgs_raw']
        b, n, s = src['img'].shape[:3]
        h, w = raw.shape[-2:]
        warped, valid = [], []
        for disp in disps:
            disp = F.interpolate(
                disp.flatten(0, 1), (h, w),
                mode='bilinear',
                align_corners=False).view(b, n, 1, h, w)
            depth = self._to_depth(disp, inputs['cam2img'][:, :, 0])
            # the target's pixels are lifted once for all its s sources
            out = warp_sources(src['img'].flatten(0, 1), depth.flatten(0, 1),
                               inputs['cam2img'][:, :, 0].flatten(0, 1),
                               src['K'].flatten(0, 1), src['T'].flatten(0, 1))
            warped.append(out['img'])
            valid.append(out['valid'])
        target = raw[:, :, 0].flatten(0, 1)
        identity = src['identity']
        if identity is not None:
            identity = identity.flatten(0, 1)
        frames = src['frames']
        if self.spatial_mode == 'separate':
            # the same camera's sources come first; split, not sliced, so
            # the backward concatenates the two gradients instead of
            # scattering each into a zero-filled copy of the whole
            own = sum(f >= 0 for f in frames)
            parts = [own, s - own]
            warped = [x.split(parts, 1) for x in warped]
            valid = [v.split(parts, 1) for v in valid]
            losses = {}
            if own:
                losses['loss_photometric'] = self._photometric_term(
                    target, [x[0] for x in warped], [v[0] for v in valid],
                    identity, frames[:own])
            if own < s:
                losses['loss_spatial'] = self.spatial_loss(
                    target, [x[1] for x in warped], [v[1] for v in valid])
            return losses
        return dict(
            loss_photometric=self._photometric_term(target, warped, valid,
                                                    identity, frames))

    def _photometric_term(self, target: Tensor, warped: List[Tensor],
                          valid: List[Tensor], identity: Optional[Tensor],
                          frames: List[int]) -> Tensor:
        """One per-pixel minimum of ``photometric_loss``.

        Args:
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
        if isinstance(self.photometric_loss, AdaptivePhotometricLoss):
            kwargs['source_frames'] = frames
        return self.photometric_loss(target, warped, **kwargs)

    def _smoothness(self, raw: Tensor, disps: List[Tensor]) -> Tensor:
        """Edge-aware smoothness, scale s weighted by 1 / 2**s, mean."""
        losses = []
        for s, disp in enumerate(disps):
            img = raw.flatten(0, 1)
            if s:
                img = F.interpolate(img, disp.shape[-2:], mode='area')
            losses.append(self.smooth_loss(disp.flatten(0, 1), img) / 2**s)
        return torch.stack(losses).mean()

    def _guard_finite(self, losses: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """Replace all losses by zero leaves if any term is not finite."""
        bad = [k for k, v in losses.items() if not torch.isfinite(v).all()]
        flag = next(iter(losses.values())).new_tensor(float(len(bad)))
        all_reduce(flag)
        if flag.item() == 0:
            return losses
        print_log(
            f'BEVScope: non-finite loss term(s) '
            f'{bad or "on another rank"}; this update is skipped',
            logger='current',
            level=logging.WARNING)
        return {
            k: torch.zeros((), device=v.device, requires_grad=True)
            for k, v in losses.items()
        }

    def parse_losses(
            self, losses: Dict[str,
                               Tensor]) -> Tuple[Tensor, Dict[str, Tensor]]:
        """Sum the ``loss_*`` terms; log each term averaged over the ranks.

        mmengine logs rank 0's own values. Averaging them (one small
        all-reduce) makes the logged losses of N processes with batch b those
        of one process with batch N * b, as the gradients already are.
        """
        loss, log_vars = super().parse_losses(losses)
        if is_distributed():
            values = torch.stack([v.detach() for v in log_vars.values()])
            all_reduce(values, op='mean')
            log_vars = OrderedDict(zip(log_vars, values))
        return loss, log_vars

    def depth_losses(self, inputs: dict, frame_ids: Sequence[int],
                     disps: List[Tensor],
                     motions: Dict[int, Tensor]) -> Dict[str, Tensor]:
        """The depth terms of a batch for given disparities and motions.

        What :meth:`loss` computes from the networks' outputs; a tool or a
        test may hand in others (e.g. the synthetic world's true depth and
        poses through :meth:`metric_to_disp`) and gets the same terms.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame ids of the photometric frames.
            disps (list[Tensor]): Sigmoid disparity per scale,
                (B, N, 1, H_s, W_s).
            motions (dict[int, Tensor]): ``T_src_from_tgt`` of each camera to
                frame index t, (B, N, 4, 4); empty without temporal sources.

        Returns:
            dict[str, Tensor]: ``loss_photometric``, ``loss_smooth`` and,
            when configured, ``loss_spatial``, ``loss_pose`` and
            ``loss_depth_cons``; float32 with autocast off, whatever
            autocast the caller runs under.
        """
        with no_autocast(disps[0]):
            return self._depth_losses(inputs, frame_ids,
                                      [d.float() for d in disps], motions)

    def _depth_losses(self, inputs: dict, frame_ids: Sequence[int],
                      disps: List[Tensor],
                      motions: Dict[int, Tensor]) -> Dict[str, Tensor]:
        """:meth:`depth_losses` of float32 disparities, autocast off."""
        src = self._photo_sources(inputs, frame_ids, motions)
        losses = self._photometric(inputs, disps, src)
        losses['loss_smooth'] = self._smoothness(inputs['imgs_raw'][:, :, 0],
                                                 disps)
        cam2ego = inputs['cam2ego'][:, :, 0]
        if self.pose_loss is not None and motions:
            losses['loss_pose'] = torch.stack(
                [self.pose_loss(m, cam2ego) for m in motions.values()]).mean()
        if self.depth_cons_loss is not None:
            cam2img = inputs['cam2img'][:, :, 0]
            cap = self.max_depth
            if self.focal_scale is not None:
                cap = cap * self._focal_factor(cam2img)
            losses['loss_depth_cons'] = self.depth_cons_loss(
                self._to_depth(disps[0], cam2img),
                cam2img,
                cam2ego,
                ego2global=inputs['ego2global'][:, :, 0],
                max_depth=cap)
        return losses

    @staticmethod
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

    def metric_to_disp(self, depth: Tensor, cam2img: Tensor) -> Tensor:
        """The sigmoid disparity whose metric depth is ``depth``.

        The inverse of the prediction's depth (focal normalisation
        included), clamped to the network's depth range.

        Args:
            depth (Tensor): (B, N, 1, H, W) metric depth.
            cam2img (Tensor): (B, N, 4, 4) intrinsics at the network input.

        Returns:
            Tensor: (B, N, 1, H, W) disparity in [0, 1].
        """
        if self.focal_scale is not None:
            depth = depth / self._focal_factor(cam2img)[..., None, None, None]
        return depth_to_disp(
            depth.clamp(self.min_depth, self.max_depth), self.min_depth,
            self.max_depth)

    def loss(self, inputs: dict,
             data_samples: SampleList) -> Dict[str, Tensor]:
        """Self-supervised losses of a batch.

        Args:
            inputs (dict): Preprocessed inputs (see class docstring).
            data_samples (list[Det3DDataSample]): With ``frame_ids`` and
                ``cam_names`` in their metainfo.

        Returns:
            dict[str, Tensor]: ``loss_photometric``, ``loss_smooth`` and,
            when configured, ``loss_spatial`` (``spatial_mode='separate'``),
            ``loss_pose``, ``loss_depth_cons`` and the ``loss_det_*`` terms
            of the detection head (alone with ``train_depth=False``).
        """
        frame_ids = self._frame_ids(inputs, data_samples)
        if self.swap_bev or len(frame_ids) + (self._history_name(
                data_samples) is not None) != inputs['imgs'].shape[2]:
            raise ValueError('BEVScope.loss: swap_bev and a partner '
                             "sample's frames (bev_swap_seed) are a test-time "
                             'control; train without them')
        if not self.train_depth:  # the detection-only control
            feats = self.extract_feat(inputs['imgs'][:, :, 0])
            bev = self.extract_bev(inputs, feats, frame_ids)
            with no_autocast(bev):
                return self._guard_finite(
                    self._det_losses(bev.float(), data_samples))
        temporal = {'temporal', 'spatio_temporal'} & set(self.sources)
        if temporal and len(frame_ids) < 2:
            raise ValueError(f'BEVScope.loss: sources {self.sources} need an '
                             f'adjacent frame, the batch has frame_ids '
                             f'{frame_ids}')
        pred = self._predict_disp(inputs, frame_ids)
        # Under autocast (bfloat16 networks) the losses stay float32: the
        # photometric error measures differences bf16's 8-bit mantissa
        # would erase (depth_losses; SurroundPoseNet's motions are float32).
        disps = pred['disp']
        imgs, cam2ego = inputs['imgs'], inputs['cam2ego'][:, :, 0]
        motions = {}
        for t in range(1, len(frame_ids) if temporal else 1):
            if self.motion_source == 'ego_pose':
                motions[t] = self.ego_motion(inputs, t)
            else:
                motions[t] = self.pose_net(imgs[:, :, 0], imgs[:, :, t],
                                           frame_ids[t], cam2ego)['cam_T_cam']
        losses = self.depth_losses(inputs, frame_ids, disps, motions)
        if self.det_head is not None:
            with no_autocast(disps[0]):
                losses.update(
                    self._det_losses(pred['bev'].float(), data_samples))
        return self._guard_finite(losses)

    # ------------------------------------------------------------------
    # inference
    # ------------------------------------------------------------------
    def _forward(
            self,
            inputs: dict,
            data_samples: Optional[SampleList] = None
    ) -> Dict[str, List[Tensor]]:
        """Network forward without losses.

        Args:
            inputs (dict): Preprocessed inputs.
            data_samples (list[Det3DDataSample], optional): Give the frame
                ids; without them only T = 1 or the first frame is used.

        Returns:
            dict: ``disp``, sigmoid disparity per scale s = 0..3,
            (B, N, 1, H / 2**s, W / 2**s).
        """
        frame_ids = self._frame_ids(inputs, data_samples)
        return self._predict_disp(inputs, frame_ids, data_samples)

    def predict(self, inputs: dict, data_samples: SampleList) -> SampleList:
        """Predict metric depth of every camera at input resolution.

        Args:
            inputs (dict): Preprocessed inputs.
            data_samples (list[Det3DDataSample]): One per sample.

        Returns:
            list[Det3DDataSample]: With ``pred_depth = PixelData(depth=
            (N, H, W))`` in metres (times ``fx / focal_scale`` with focal
            normalisation) and, with a detection head,
            ``pred_instances_3d`` (``bboxes_3d``, ``scores_3d``,
            ``labels_3d``) and an empty ``pred_instances`` (as mmdet3d's
            ``NuScenesMetric`` reads them).
        """
        out = self._forward(inputs, data_samples)
        cam2img = inputs['cam2img'][:, :, 0]
        depth = self._to_depth(out['disp'][0].float(), cam2img)
        for sample, d in zip(data_samples, depth):
            sample.pred_depth = PixelData(depth=d[:, 0])
        if self.det_head is not None:
            self._predict_det(out['bev'], data_samples)
        return data_samples

    # ------------------------------------------------------------------
    # joint detection
    # ------------------------------------------------------------------
    def _build_det_head(self, det_head: OptConfigType, det_neck: OptConfigType,
                        weight: float, train_depth: bool) -> None:
        """Build the detection head (and neck) on the encoder's BEV grid."""
        self.det_head = self.det_neck = None
        self.det_loss_weight = weight
        self.train_depth = train_depth
        if det_head is None:
            if det_neck is not None:
                raise ValueError('BEVScope: det_neck feeds a det_head; none '
                                 'is given')
            if not train_depth:
                raise ValueError('BEVScope: train_depth=False leaves nothing '
                                 'to train without a det_head')
            return
        if self.bev_encoder is None:
            raise ValueError('BEVScope: det_head reads the BEV feature; it '
                             'needs a bev_encoder')
        check_det_classes(det_head, SurroundDepthDataset.METAINFO['classes'])
        enc = self.bev_encoder
        channels, grid = enc.out_channels, enc.bev_shape
        if det_neck is not None:
            self.det_neck = MODELS.build(det_neck)
            channels, grid = det_neck_grid(self.det_neck, channels, grid)
        self.det_head = MODELS.build(
            fit_det_head(det_head, channels, grid, enc.pc_range))

    def _det_feats(self, bev: Tensor) -> List[Tensor]:
        """The detection head's input: ``[bev]`` or the neck's output."""
        return [bev] if self.det_neck is None else list(self.det_neck([bev]))

    def init_weights(self) -> None:
        """Initialise; give the detection heatmaps their focal-loss prior.

        mmengine initialises a module's children that have
        ``init_weights``; mmdet3d 1.4's ``CenterHead`` keeps its
        ``SeparateHead`` s in a torch ``nn.ModuleList``, which has none, so
        ``SeparateHead.init_weights`` never runs (mmdetection3d issue
        #1554) and the heatmap logits start at p = 0.5 everywhere. Only
        the prior of CenterNet is applied here: the last heatmap layer's
        bias set to ``init_bias`` (-2.19, p = 0.1), not the Kaiming
        fan-out init ``SeparateHead`` would also apply, which gives its
        1-2 channel output layers logits of std ~6 (the untrained heatmap
        loss: docs/detection.md).
        """
        super().init_weights()
        if self.det_head is None:
            return
        for module in self.det_head.modules():
            heatmap = getattr(module, 'heatmap', None)
            if isinstance(heatmap, nn.Sequential) and hasattr(
                    module, 'init_bias'):
                nn.init.constant_(heatmap[-1].bias, module.init_bias)

    def _det_losses(self, bev: Tensor,
                    data_samples: SampleList) -> Dict[str, Tensor]:
        """``loss_det_*`` of the boxes in ``gt_instances_3d``.

        Args:
            bev (Tensor): (B, C, Hb, Wb) BEV feature.
            data_samples (list[Det3DDataSample]): With ``gt_instances_3d``
                (``bboxes_3d`` LiDAR boxes with velocity, ``labels_3d``).

        Returns:
            dict[str, Tensor]: ``loss_det_heatmap``, ``loss_det_bbox`` (for
            CenterHead), times ``det_loss_weight``.
        """
        for ds in data_samples:
            gt = ds.get('gt_instances_3d', InstanceData())
            if 'bboxes_3d' not in gt or 'labels_3d' not in gt:
                raise ValueError(
                    f'BEVScope: sample {ds.metainfo.get("token")} has no '
                    f'gt_instances_3d boxes for the det_head; put '
                    f'LoadAnnotations3D in the train pipeline')
        return det_loss_terms(
            self.det_head.loss(self._det_feats(bev), data_samples),
            self.det_loss_weight)

    def _predict_det(self, bev: Tensor, data_samples: SampleList) -> None:
        """Set ``pred_instances_3d`` and ``pred_instances`` of each sample."""
        for ds in data_samples:
            if 'box_type_3d' not in ds.metainfo:
                ds.set_metainfo(dict(box_type_3d=LiDARInstance3DBoxes))
        self.add_pred_to_datasample(
            data_samples,
            self.det_head.predict(self._det_feats(bev), data_samples))

    # ------------------------------------------------------------------
    # checkpoints
    # ------------------------------------------------------------------
    def _load_from_state_dict(self, state_dict: dict, prefix: str, *args,
                              **kwargs) -> None:
        """Refuse a checkpoint of another architecture with a clear error.

        mmengine loads checkpoints non-strictly and only warns; a BEVScope
        checkpoint with other sizes, or one without the BEV encoder, would
        then silently leave parts random. Any missing, unexpected or
        mis-shaped parameter of this model raises instead.
        """
        own = {prefix + k: v for k, v in self.state_dict().items()}
        given = {k for k in state_dict if k.startswith(prefix)}
        missing = sorted(set(own) - given)
        unexpected = sorted(given - set(own))
        shapes = [
            f'{k}: checkpoint {tuple(state_dict[k].shape)} vs model '
            f'{tuple(v.shape)}' for k, v in own.items()
            if k in state_dict and state_dict[k].shape != v.shape
        ]
        if missing or unexpected or shapes:

            def modules(keys):
                return sorted({k[len(prefix):].split('.')[0] for k in keys})

            raise RuntimeError(
                'BEVScope: the checkpoint is from another architecture: '
                f'{len(missing)} missing keys (in {modules(missing)}, e.g. '
                f'{missing[:3]}), {len(unexpected)} unexpected keys (in '
                f'{modules(unexpected)}, e.g. {unexpected[:3]}), '
                f'{len(shapes)} shape mismatches {shapes[:3]}')
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
