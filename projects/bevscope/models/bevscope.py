"""BEVScope: self-supervised surround-view depth with BEV features.

The detector reads like the paper's Fig. 2 (docs/design.md "Data flow"): a
shared ResNet reads every camera of the target frame (its stem feature at
stride 2 and four stages), an FPN neck feeds the BEV encoder,
:class:`ScopeHead` fuses the image features with the BEV and decodes
disparity at four scales, the pose network predicts each camera's motion
to the adjacent frames, and the photometric, smoothness, pose- and
depth-consistency losses supervise it. It composes the parts from their
own modules: view synthesis and the depth terms (``view_synthesis.py``),
the test-time history cache (``history_cache.py``) and the detection glue
(``dense_heads/bev_det.py``).
"""
from collections import OrderedDict
from typing import Dict, List, Optional, Sequence, Tuple

import torch
from mmdet3d.models.detectors import Base3DDetector
from mmdet3d.registry import MODELS
from mmdet3d.structures.det3d_data_sample import SampleList
from mmdet3d.utils import ConfigType, OptConfigType, OptMultiConfig
from mmengine.dist import all_reduce, is_distributed
from mmengine.structures import PixelData
from torch import Tensor

from ..datasets import SurroundDepthDataset
from .bev_encoders.base import check_encoder_inputs, eval_mode
from .dense_heads import (build_det_modules, det_feats, det_losses,
                          init_heatmap_prior, set_box_type)
from .frame_layout import check_frame_ids, history_name, split_partner
from .geometry import depth_to_disp, inverse, no_autocast
from .history_cache import HistoryCache
from .losses.utils import guard_finite
from .resnet_stem import resnet_channels, resnet_features
from .scope_head import fit_depth_head
from .strict_loading import check_architecture
from .view_synthesis import (check_options, check_photometric_loss, depth_cap,
                             depth_consistency, ego_motion, photo_sources,
                             photometric_terms, pose_consistency, smoothness,
                             spatial_loss_like, synthesise, to_depth, to_disp,
                             upsample)


@MODELS.register_module()
class BEVScope(Base3DDetector):
    """Self-supervised surround-view depth estimation with BEV fusion.

    Inputs come from ``SurroundDepthDataPreprocessor``: ``imgs`` and
    ``imgs_raw`` (B, N, T, 3, H, W), ``cam2img``/``cam2ego``/``ego2global``
    (B, N, T, 4, 4) per frame, ``lidar2img`` (B, N, 4, 4), ``lidar2ego`` and
    ``lidar_ego2global`` (B, 4, 4). Index 0 of T is the target frame; the
    data samples' ``frame_ids`` name the others, then a history frame for
    the temporal BEV (e.g. ``[0, -1, 1, 'prev_keyframe']``; the losses
    never see it) and a partner's frames for ``swap_bev``
    (``frame_layout.py``).

    BEV encoder: any :class:`BaseBEVEncoder`; the model relies only on its
    contract. An encoder that ``uses_history`` (BEVFormer, BEVDet4D) gets
    the ``state`` of the history frame with ``curr2prev`` when the batch
    has a history frame and ``temporal_bev``: built from the history images
    without gradient and with backbone, neck and encoder in eval mode, in
    the LiDAR frame placed at the ego pose of camera 0's history frame.
    Nothing is kept between batches in training (so ``--resume`` continues
    exactly and samples are independent). In evaluation, with
    ``history_cache`` and the previous keyframe as history, each sample's
    state is kept for the next one (:class:`HistoryCache`,
    ``history_states``); ``train()`` clears it.

    Photometric sources (``sources``) and where the cross-camera ones go
    (``spatial_mode``): see ``view_synthesis.py`` (docs/design.md
    "Losses"). All losses compare the un-augmented ``imgs_raw``; the
    networks see ``imgs``.

    Focal-normalised depth (``focal_scale``, paper Sec. IV after Lee et al.
    and SurroundDepth): the metric depth, for the losses and the
    prediction alike, is the network's times ``fx / focal_scale``
    (:meth:`to_depth`), so one decoder serves cameras of different focal
    lengths (``min_depth``, ``max_depth`` and ``init_depth`` are then
    normalised depths).

    A non-finite loss term skips the update (``losses.utils.guard_finite``):
    a warning names the term(s) and every loss is replaced by a zero leaf
    tensor, so the optimizer leaves weights and moments untouched, on every
    rank together.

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
            partner, whose frames the dataset appends (``bev_swap_seed``),
            built by the same encoder with the partner's history computed
            (never cached); features, depth and a detection head use the
            sample's own (docs/encoders.md "Fair ablations"). Test time
            only. Defaults to False.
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
            e.g. mmdet3d's ``CenterHead``; its ``in_channels`` and BEV grid
            are filled in from the encoder, given ones must agree
            (``dense_heads/bev_det.py``). Defaults to None (depth only).
        det_neck (dict, optional): A neck from ``[bev]`` to the head's one
            map, e.g. mmdet3d's ``SECONDFPN`` upsampling by ``s`` (the
            head's grid is then the neck's output's, over the same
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
            training), depth head and pose net frozen (``requires_grad``
            False, as DDP needs). Defaults to True.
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
        check_options(sources, motion_source, spatial_mode, spatial_weight,
                      focal_scale)
        self.motion_source = motion_source
        self.cam_names = list(cam_names)
        self.sources = tuple(sources)
        self.spatial_mode = spatial_mode
        self.spatial_weight = spatial_weight
        self.focal_scale = focal_scale
        self.temporal_bev = temporal_bev
        self.zero_bev = zero_bev
        self.swap_bev = swap_bev
        if zero_bev and swap_bev:
            raise ValueError('BEVScope: zero_bev and swap_bev are two '
                             'controls; set one')
        self.history_cache = history_cache
        self.history_states = HistoryCache()
        self.min_depth = min_depth
        self.max_depth = max_depth
        self.backbone = MODELS.build(backbone)
        stem_channels, stage_channels = resnet_channels(self.backbone)
        if img_neck is not None and bev_encoder is None:
            raise ValueError('BEVScope: img_neck feeds the BEV encoder; set '
                             'it to None with bev_encoder=None')
        self.img_neck = None
        if img_neck is not None:
            self.img_neck = MODELS.build(
                dict(dict(in_channels=stage_channels), **img_neck))
        disp_init = None
        if init_depth is not None:
            if not min_depth < init_depth < max_depth:
                raise ValueError(f'BEVScope: init_depth={init_depth} must lie '
                                 f'in ({min_depth}, {max_depth})')
            disp_init = float(
                depth_to_disp(torch.tensor(init_depth), min_depth, max_depth))
        self.bev_encoder = None
        if bev_encoder is not None:
            self.bev_encoder = MODELS.build(bev_encoder)
            check_encoder_inputs(self.bev_encoder, self.img_neck,
                                 stage_channels)
        elif zero_bev or swap_bev:
            control = 'zero_bev' if zero_bev else 'swap_bev'
            raise ValueError(f'BEVScope: {control}=True replaces the BEV of '
                             f'a bev_encoder; none is given')
        self.depth_head = MODELS.build(
            fit_depth_head(depth_head, [stem_channels] + stage_channels,
                           len(self.cam_names), self.bev_encoder, disp_init))
        self.pose_net = MODELS.build(pose_net)
        if motion_source == 'ego_pose':  # no gradient: frozen (and DDP-safe)
            self.pose_net.requires_grad_(False)
        self.photometric_loss = MODELS.build(photometric_loss)
        check_photometric_loss(self.photometric_loss, self.sources)
        self.spatial_loss = None
        if spatial_mode == 'separate':
            self.spatial_loss = spatial_loss_like(self.photometric_loss,
                                                  spatial_weight)
        self.smooth_loss = MODELS.build(smooth_loss)
        self.pose_loss = None if pose_loss is None else MODELS.build(pose_loss)
        self.depth_cons_loss = None if depth_cons_loss is None else \
            MODELS.build(depth_cons_loss)
        self.det_loss_weight = det_loss_weight
        self.train_depth = train_depth
        head, neck = build_det_modules(
            det_head, det_neck, self.bev_encoder, train_depth,
            SurroundDepthDataset.METAINFO['classes'])
        self.det_neck, self.det_head = neck, head  # the neck's keys first
        if not train_depth:
            self.depth_head.requires_grad_(False)
            self.pose_net.requires_grad_(False)

    # ------------------------------------------------------------------
    # features
    # ------------------------------------------------------------------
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
        feats = resnet_features(self.backbone, imgs.flatten(0, 1))
        mlvl = []
        if self.bev_encoder is not None:
            mlvl = feats[1:]
            if self.img_neck is not None:
                mlvl = self.img_neck(mlvl)
        return dict(
            img_feats=[f.view(b, n, *f.shape[1:]) for f in feats],
            mlvl_feats=[f.view(b, n, *f.shape[1:]) for f in mlvl])

    def history_state(self, inputs: dict, index: int) -> Dict[str, Tensor]:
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
        """:meth:`HistoryCache.keys_of` the batch where the cache may be
        used (evaluation, ``history_cache``); else None."""
        if self.training or not self.history_cache:
            return None
        return HistoryCache.keys_of(data_samples)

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
                test-time history cache (:class:`HistoryCache`), which
                gives or computes (:meth:`history_state`) the history and
                keeps this batch's states. Defaults to None.

        Returns:
            Tensor or None: (B, C, Hb, Wb) in the keyframe's LiDAR frame
            (see :class:`BaseBEVEncoder`).
        """
        encoder = self.bev_encoder
        if encoder is None:
            return None
        keys = self._cache_keys(data_samples)
        history = curr2prev = None
        index = len(frame_ids)
        if (encoder.uses_history and self.temporal_bev
                and inputs['imgs'].shape[2] > index):
            hist = self.history_states.gather(
                inputs, keys, lambda sub: self.history_state(sub, index))
            history, curr2prev = hist['history'], hist['curr2prev']
        out = encoder(feats['mlvl_feats'], inputs['lidar2img'],
                      tuple(inputs['imgs'].shape[-2:]), history, curr2prev)
        if keys is not None and out['state'] is not None:
            self.history_states.store(
                keys, out['state'],
                inputs['lidar_ego2global'] @ inputs['lidar2ego'])
        return out['bev']

    def forward_depth(
            self,
            inputs: dict,
            frame_ids: Sequence[int],
            data_samples: Optional[SampleList] = None) -> Dict[str, list]:
        """Disparity of every camera of the target frame, and the BEV.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame ids of the photometric frames
                (:meth:`frame_ids`).
            data_samples (list[Det3DDataSample], optional): For the
                test-time history cache and a partner's frames. Defaults to
                None.

        Returns:
            dict: ``disp``, list over scales of (B, N, 1, H_s, W_s), and
            ``bev`` the encoder's BEV feature (B, C, Hb, Wb) or None (for a
            detection head; the sample's own, not zeroed by ``zero_bev`` nor
            swapped by ``swap_bev``).
        """
        inputs, partner = split_partner(inputs, data_samples, self.swap_bev)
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

    def partner_bev(self, partner: dict) -> Tensor:
        """BEV of a partner sample from its own frames (``swap_bev``).

        The same computation as the partner's own BEV with its history
        computed, not cached (``data_samples`` is not given).

        Args:
            partner (dict): :func:`frame_layout.split_partner`'s partner
                inputs.

        Returns:
            Tensor: (B, C, Hb, Wb) in the partner's LiDAR frame.
        """
        feats = self.extract_feat(partner['imgs'][:, :, 0])
        return self.extract_bev(partner, feats, [0])

    def train(self, mode: bool = True) -> 'BEVScope':
        """Set the mode; forget the test-time history cache."""
        self.history_states.clear()
        return super().train(mode)

    # ------------------------------------------------------------------
    # input checks
    # ------------------------------------------------------------------
    def frame_ids(self, inputs: dict,
                  data_samples: Optional[SampleList]) -> List[int]:
        """Check the batch against the config; return its frame ids.

        Args:
            inputs (dict): Preprocessed inputs.
            data_samples (list[Det3DDataSample], optional): With
                ``frame_ids`` and ``cam_names``; without them T must be 1.

        Returns:
            list[int]: The photometric frames' ids, target first
            (:func:`frame_layout.check_frame_ids`).
        """
        return check_frame_ids(inputs, data_samples, self.cam_names)

    # ------------------------------------------------------------------
    # losses (view_synthesis.py)
    # ------------------------------------------------------------------
    def to_depth(self, disp: Tensor, cam2img: Tensor) -> Tensor:
        """Metric depth of the sigmoid disparity of every camera.

        Args:
            disp (Tensor): (B, N, 1, H, W) disparity in [0, 1].
            cam2img (Tensor): (B, N, 4, 4) intrinsics of the target frame at
                the network input.

        Returns:
            Tensor: (B, N, 1, H, W) depth in metres; times ``fx /
            focal_scale`` with focal normalisation.
        """
        return to_depth(disp, cam2img, self.min_depth, self.max_depth,
                        self.focal_scale)

    def metric_to_disp(self, depth: Tensor, cam2img: Tensor) -> Tensor:
        """The sigmoid disparity whose metric depth is ``depth``.

        The inverse of :meth:`to_depth` (focal normalisation included),
        clamped to the network's depth range.

        Args:
            depth (Tensor): (B, N, 1, H, W) metric depth.
            cam2img (Tensor): (B, N, 4, 4) intrinsics at the network input.

        Returns:
            Tensor: (B, N, 1, H, W) disparity in [0, 1].
        """
        return to_disp(depth, cam2img, self.min_depth, self.max_depth,
                       self.focal_scale)

    #: Each camera's motion to frame index t from the recorded poses,
    #: ``ego_motion(inputs, t)`` -> (B, N, 4, 4) ``T_src_from_tgt``.
    ego_motion = staticmethod(ego_motion)

    def motions(self, inputs: dict,
                frame_ids: Sequence[int]) -> Dict[int, Tensor]:
        """Each camera's motion to every adjacent frame, from
        ``motion_source``.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame ids of the photometric frames.

        Returns:
            dict[int, Tensor]: ``T_src_from_tgt`` (B, N, 4, 4) per frame
            index t >= 1; empty without temporal sources.
        """
        temporal = {'temporal', 'spatio_temporal'} & set(self.sources)
        imgs, cam2ego = inputs['imgs'], inputs['cam2ego'][:, :, 0]
        motions = {}
        for t in range(1, len(frame_ids) if temporal else 1):
            if self.motion_source == 'ego_pose':
                motions[t] = self.ego_motion(inputs, t)
            else:
                motions[t] = self.pose_net(imgs[:, :, 0], imgs[:, :, t],
                                           frame_ids[t], cam2ego)['cam_T_cam']
        return motions

    def photo_sources(self, inputs: dict, frame_ids: Sequence[int],
                      motions: Dict[int, Tensor]) -> dict:
        """:func:`view_synthesis.photo_sources` of the model's ``sources``.
        """
        return photo_sources(inputs, frame_ids, motions, self.sources)

    def photometric(self, inputs: dict, disps: List[Tensor],
                    src: dict) -> Dict[str, Tensor]:
        """Multi-scale photometric terms at input resolution.

        Args:
            inputs (dict): Preprocessed inputs.
            disps (list[Tensor]): Disparity per scale, (B, N, 1, H_s, W_s).
            src (dict): :meth:`photo_sources`.

        Returns:
            dict[str, Tensor]: ``loss_photometric`` and, with
            ``spatial_mode='separate'`` and cross-camera sources,
            ``loss_spatial`` (:func:`view_synthesis.photometric_terms`).
        """
        raw, cam2img = inputs['imgs_raw'], inputs['cam2img'][:, :, 0]
        depths = [
            self.to_depth(disp, cam2img)
            for disp in upsample(disps, raw.shape[-2:])
        ]
        return photometric_terms(raw[:, :,
                                     0], synthesise(src, depths, cam2img), src,
                                 self.photometric_loss, self.spatial_loss,
                                 self.spatial_mode)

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
            disps = [d.float() for d in disps]
            losses = self.photometric(
                inputs, disps, self.photo_sources(inputs, frame_ids, motions))
            losses['loss_smooth'] = smoothness(self.smooth_loss,
                                               inputs['imgs_raw'][:, :,
                                                                  0], disps)
            if self.pose_loss is not None and motions:
                losses['loss_pose'] = pose_consistency(
                    self.pose_loss, motions, inputs['cam2ego'][:, :, 0])
            if self.depth_cons_loss is not None:
                cam2img = inputs['cam2img'][:, :, 0]
                losses['loss_depth_cons'] = depth_consistency(
                    self.depth_cons_loss, self.to_depth(disps[0],
                                                        cam2img), inputs,
                    depth_cap(cam2img, self.max_depth, self.focal_scale))
        return losses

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
        frame_ids = self.frame_ids(inputs, data_samples)
        loaded = len(frame_ids) + (history_name(data_samples) is not None)
        if self.swap_bev or loaded != inputs['imgs'].shape[2]:
            raise ValueError('BEVScope.loss: swap_bev and a partner '
                             "sample's frames (bev_swap_seed) are a test-time "
                             'control; train without them')
        if not self.train_depth:  # the detection-only control
            feats = self.extract_feat(inputs['imgs'][:, :, 0])
            bev = self.extract_bev(inputs, feats, frame_ids)
            with no_autocast(bev):
                return guard_finite(
                    det_losses(self.det_head, self.det_neck, bev.float(),
                               data_samples, self.det_loss_weight))
        temporal = {'temporal', 'spatio_temporal'} & set(self.sources)
        if temporal and len(frame_ids) < 2:
            raise ValueError(f'BEVScope.loss: sources {self.sources} need an '
                             f'adjacent frame, the batch has frame_ids '
                             f'{frame_ids}')
        pred = self.forward_depth(inputs, frame_ids)
        # Under autocast (bfloat16 networks) the losses stay float32: the
        # photometric error measures differences bf16's 8-bit mantissa
        # would erase (depth_losses; SurroundPoseNet's motions are float32).
        disps = pred['disp']
        losses = self.depth_losses(inputs, frame_ids, disps,
                                   self.motions(inputs, frame_ids))
        if self.det_head is not None:
            with no_autocast(disps[0]):
                losses.update(
                    det_losses(self.det_head, self.det_neck,
                               pred['bev'].float(), data_samples,
                               self.det_loss_weight))
        return guard_finite(losses)

    # ------------------------------------------------------------------
    # inference
    # ------------------------------------------------------------------
    def _forward(
            self,
            inputs: dict,
            data_samples: Optional[SampleList] = None
    ) -> Dict[str, List[Tensor]]:
        """Network forward without losses (``forward(mode='tensor')``).

        Args:
            inputs (dict): Preprocessed inputs.
            data_samples (list[Det3DDataSample], optional): Give the frame
                ids; without them only T = 1 or the first frame is used.

        Returns:
            dict: ``disp``, sigmoid disparity per scale s = 0..3,
            (B, N, 1, H / 2**s, W / 2**s), and ``bev``
            (:meth:`forward_depth`).
        """
        frame_ids = self.frame_ids(inputs, data_samples)
        return self.forward_depth(inputs, frame_ids, data_samples)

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
        depth = self.to_depth(out['disp'][0].float(), cam2img)
        for sample, d in zip(data_samples, depth):
            sample.pred_depth = PixelData(depth=d[:, 0])
        if self.det_head is not None:
            set_box_type(data_samples)
            self.add_pred_to_datasample(
                data_samples,
                self.det_head.predict(
                    self.det_feats(out['bev']), data_samples))
        return data_samples

    # ------------------------------------------------------------------
    # joint detection (dense_heads/bev_det.py)
    # ------------------------------------------------------------------
    def det_feats(self, bev: Tensor) -> List[Tensor]:
        """The detection head's input: ``[bev]`` or the neck's output.

        Args:
            bev (Tensor): (B, C, Hb, Wb) BEV feature.

        Returns:
            list[Tensor]: One map, (B, C', Hd, Wd).
        """
        return det_feats(self.det_neck, bev)

    def init_weights(self) -> None:
        """Initialise; give the detection heatmaps their focal-loss prior
        (:func:`init_heatmap_prior`: mmengine never runs CenterHead's
        ``SeparateHead.init_weights``)."""
        super().init_weights()
        if self.det_head is not None:
            init_heatmap_prior(self.det_head)

    # ------------------------------------------------------------------
    # checkpoints
    # ------------------------------------------------------------------
    def _load_from_state_dict(self, state_dict: dict, prefix: str, *args,
                              **kwargs) -> None:
        """Refuse a checkpoint of another architecture with a clear error.

        mmengine loads checkpoints non-strictly and only warns, which would
        leave parts random; any missing, unexpected or mis-shaped tensor of
        this model raises instead (:func:`check_architecture`).
        """
        check_architecture(self.state_dict(), state_dict, prefix)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
