"""BEVScope: self-supervised surround-view depth with BEV features.

The detector ties the parts together (DESIGN "Data flow"): a shared ResNet
reads every camera of the target frame (its stem feature at stride 2 and
four stages), an FPN neck feeds the BEV encoder, :class:`ScopeHead` fuses
the image features with the BEV and decodes disparity at four scales, the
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
from mmdet3d.structures.det3d_data_sample import SampleList
from mmdet3d.utils import ConfigType, OptConfigType, OptMultiConfig
from mmengine.dist import all_reduce, is_distributed
from mmengine.logging import print_log
from mmengine.structures import PixelData
from torch import Tensor

from .geometry import depth_to_disp, disp_to_depth, inverse, warp
from .losses import AdaptivePhotometricLoss
from .losses.depth_consistency import ring_pairs

SOURCES = ('temporal', 'spatial', 'spatio_temporal')


@MODELS.register_module()
class BEVScope(Base3DDetector):
    """Self-supervised surround-view depth estimation with BEV fusion.

    Inputs come from ``SurroundDepthDataPreprocessor``: ``imgs`` and
    ``imgs_raw`` (B, N, T, 3, H, W), ``cam2img``/``cam2ego``/``ego2global``
    (B, N, T, 4, 4) per frame, ``lidar2img`` (B, N, 4, 4), ``lidar2ego`` and
    ``lidar_ego2global`` (B, 4, 4). Index 0 of T is the target frame; the
    data samples' ``frame_ids`` name the others.

    Temporal BEV: when the batch holds frame -1 and the encoder is given,
    the previous BEV is built from the t-1 images without gradient, in the
    LiDAR frame placed at the ego pose of camera 0's t-1 frame, and passed
    with ``curr2prev`` to the encoder. Nothing is kept between batches (so
    ``--resume`` continues exactly and samples are independent).

    Photometric sources (``sources``): ``temporal`` (the adjacent frames of
    the same camera, predicted motion), ``spatial`` (the two ring neighbours
    at t, known extrinsics and per-camera ego poses: metric scale) and
    ``spatio_temporal`` (ring neighbours at t +- 1, predicted motion of the
    neighbour composed with the extrinsics). All compete in one per-pixel
    minimum (FSM); warped pixels outside a source image never win; the
    unwarped temporal sources are the automasking candidates.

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
            ``num_cams``, ``use_bev``, ``bev_channels`` and ``bev_shape``
            are filled in from the backbone, ``cam_names`` and the BEV
            encoder.
        pose_net (dict): :class:`SurroundPoseNet` config.
        photometric_loss (dict): (Adaptive)PhotometricLoss config.
        smooth_loss (dict): SmoothnessLoss config.
        cam_names (Sequence[str]): Camera order the model is built for;
            every batch must have exactly these cameras in this order.
        img_neck (dict, optional): Neck between backbone stages and BEV
            encoder, e.g. ``mmdet.FPN``; ``in_channels`` is filled in from
            the backbone. Defaults to None.
        bev_encoder (dict, optional): BEV encoder config; None gives the
            camera-only ablation. Defaults to None.
        pose_loss (dict, optional): PoseConsistencyLoss config.
            Defaults to None.
        depth_cons_loss (dict, optional): DepthConsistencyLoss config.
            Defaults to None.
        sources (Sequence[str]): Photometric sources, a subset of
            ``('temporal', 'spatial', 'spatio_temporal')``.
            Defaults to ('temporal', ).
        temporal_bev (bool): Give the BEV encoder the previous frame's BEV
            when frame -1 is in the batch. Defaults to True.
        min_depth (float): Depth of disparity 1, metres. Defaults to 0.1.
        max_depth (float): Depth of disparity 0, metres. Defaults to 80.0.
        init_depth (float, optional): Depth the untrained head predicts
            (sets ``depth_head.disp_init``). Defaults to None (sigmoid 0.5,
            about 2 * min_depth).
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
                 sources: Sequence[str] = ('temporal', ),
                 temporal_bev: bool = True,
                 min_depth: float = 0.1,
                 max_depth: float = 80.0,
                 init_depth: Optional[float] = None,
                 data_preprocessor: OptConfigType = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(
            data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        unknown = set(sources) - set(SOURCES)
        if unknown or not sources:
            raise ValueError(f'BEVScope: sources must be a non-empty subset '
                             f'of {SOURCES}, got {tuple(sources)}')
        self.cam_names = list(cam_names)
        self.sources = tuple(sources)
        self.temporal_bev = temporal_bev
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
            head.update(
                bev_channels=self.bev_encoder.out_channels,
                bev_shape=(self.bev_encoder.bev_h, self.bev_encoder.bev_w))
        if depth_head.get('use_bev', head['use_bev']) != head['use_bev']:
            raise ValueError('BEVScope: depth_head.use_bev must match whether '
                             'a bev_encoder is given (set bev_encoder=None '
                             'for camera-only fusion)')
        self.depth_head = MODELS.build(dict(head, **depth_head))
        self.pose_net = MODELS.build(pose_net)
        self.photometric_loss = MODELS.build(photometric_loss)
        self.smooth_loss = MODELS.build(smooth_loss)
        self.pose_loss = None if pose_loss is None else MODELS.build(pose_loss)
        self.depth_cons_loss = None if depth_cons_loss is None else \
            MODELS.build(depth_cons_loss)

    # ------------------------------------------------------------------
    # features
    # ------------------------------------------------------------------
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

    def _prev_bev(self, inputs: dict, prev: int) -> Tuple[Tensor, Tensor]:
        """BEV of frame t-1 (no gradient) and the current->previous motion.

        The previous "LiDAR" frame is the keyframe's LiDAR mounting placed
        at the ego pose of camera 0's t-1 frame.

        Args:
            inputs (dict): Preprocessed inputs (see class docstring).
            prev (int): Index of frame -1 on the T axis.

        Returns:
            tuple[Tensor, Tensor]: ``prev_bev`` (B, C, Hb, Wb) and
            ``curr2prev`` (B, 4, 4).
        """
        lidar2ego = inputs['lidar2ego']
        curr2global = inputs['lidar_ego2global'] @ lidar2ego
        prev2global = inputs['ego2global'][:, 0, prev] @ lidar2ego
        cam2global = inputs['ego2global'][:, :, prev] @ \
            inputs['cam2ego'][:, :, prev]
        lidar2img = inputs['cam2img'][:, :, prev] @ inverse(cam2global) @ \
            prev2global[:, None]
        with torch.no_grad():
            feats = self.extract_feat(inputs['imgs'][:, :, prev])
            prev_bev = self.bev_encoder(feats['mlvl_feats'], lidar2img,
                                        tuple(inputs['imgs'].shape[-2:]))
        return prev_bev, inverse(prev2global) @ curr2global

    def _predict_disp(self, inputs: dict,
                      frame_ids: Sequence[int]) -> Dict[str, List[Tensor]]:
        """Disparity of every camera of the target frame.

        Args:
            inputs (dict): Preprocessed inputs.
            frame_ids (Sequence[int]): Frame id of each index of the T axis.

        Returns:
            dict: ``disp``, list over scales of (B, N, 1, H_s, W_s).
        """
        imgs = inputs['imgs']
        feats = self.extract_feat(imgs[:, :, 0])
        bev = None
        if self.bev_encoder is not None:
            prev_bev = curr2prev = None
            if self.temporal_bev and -1 in frame_ids:
                prev_bev, curr2prev = self._prev_bev(inputs,
                                                     frame_ids.index(-1))
            bev = self.bev_encoder(feats['mlvl_feats'], inputs['lidar2img'],
                                   tuple(imgs.shape[-2:]), prev_bev, curr2prev)
        return self.depth_head(feats['img_feats'], bev)

    # ------------------------------------------------------------------
    # input checks
    # ------------------------------------------------------------------
    def _frame_ids(self, inputs: dict,
                   data_samples: Optional[SampleList]) -> List[int]:
        """Check the batch against the config; return its frame ids."""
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
            ids = [int(f) for f in meta.get('frame_ids', [0])]
            if ids != [int(f) for f in metas[0].get('frame_ids', [0])]:
                raise ValueError('BEVScope: samples of one batch have '
                                 'different frame_ids')
        if len(ids) != t or ids[0] != 0:
            raise ValueError(f'BEVScope: frame_ids {ids} must start with the '
                             f'target 0 and match the {t} frames of imgs')
        return ids

    # ------------------------------------------------------------------
    # losses
    # ------------------------------------------------------------------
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
            4), ``T`` (B, N, S, 4, 4) and ``identity`` the unwarped temporal
            sources (B, N, S_t, 3, H, W) or None without temporal ones.
        """
        raw, K = inputs['imgs_raw'], inputs['cam2img']
        imgs, Ks, Ts = [], [], []
        temporal = list(motions)
        if 'temporal' in self.sources:
            for t in temporal:
                imgs.append(raw[:, :, t])
                Ks.append(K[:, :, t])
                Ts.append(motions[t])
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
                if 'spatio_temporal' in self.sources:
                    for t in temporal:
                        imgs.append(raw[:, idx, t])
                        Ks.append(K[:, idx, t])
                        Ts.append(motions[t][:, idx] @ T_sp)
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
            identity=identity)

    def _photometric(self, inputs: dict, disps: List[Tensor],
                     src: Dict[str, Tensor]) -> Tensor:
        """Multi-scale photometric loss at input resolution."""
        raw = inputs['imgs_raw']
        b, n, s = src['img'].shape[:3]
        h, w = raw.shape[-2:]
        K_tgt = inputs['cam2img'][:, :, 0:1].expand(-1, -1, s, -1, -1)
        warped, valid = [], []
        for disp in disps:
            disp = F.interpolate(
                disp.flatten(0, 1), (h, w),
                mode='bilinear',
                align_corners=False)
            depth = disp_to_depth(disp, self.min_depth, self.max_depth).depth
            depth = depth.view(b, n, 1, 1, h, w).expand(-1, -1, s, -1, -1, -1)
            out = warp(src['img'].flatten(0, 2), depth.flatten(0, 2),
                       K_tgt.flatten(0, 2), src['K'].flatten(0, 2),
                       src['T'].flatten(0, 2))
            warped.append(out['img'].view(b * n, s, 3, h, w))
            valid.append(out['valid'].view(b * n, s, 1, h, w))
        identity = src['identity']
        kwargs = dict(
            identity=None if identity is None else identity.flatten(0, 1),
            valid=valid)
        if isinstance(self.photometric_loss, AdaptivePhotometricLoss):
            kwargs['sources_raw'] = src['img'].flatten(0, 1)
        return self.photometric_loss(raw[:, :, 0].flatten(0, 1), warped,
                                     **kwargs)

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

    def loss(self, inputs: dict,
             data_samples: SampleList) -> Dict[str, Tensor]:
        """Self-supervised losses of a batch.

        Args:
            inputs (dict): Preprocessed inputs (see class docstring).
            data_samples (list[Det3DDataSample]): With ``frame_ids`` and
                ``cam_names`` in their metainfo.

        Returns:
            dict[str, Tensor]: ``loss_photometric``, ``loss_smooth`` and,
            when configured, ``loss_pose`` and ``loss_depth_cons``.
        """
        frame_ids = self._frame_ids(inputs, data_samples)
        temporal = {'temporal', 'spatio_temporal'} & set(self.sources)
        if temporal and len(frame_ids) < 2:
            raise ValueError(f'BEVScope.loss: sources {self.sources} need an '
                             f'adjacent frame, the batch has frame_ids '
                             f'{frame_ids}')
        disps = self._predict_disp(inputs, frame_ids)['disp']
        imgs, cam2ego = inputs['imgs'], inputs['cam2ego'][:, :, 0]
        motions = {
            t:
            self.pose_net(imgs[:, :, 0], imgs[:, :, t], frame_ids[t],
                          cam2ego)['cam_T_cam']
            for t in range(1, len(frame_ids)) if temporal
        }
        src = self._photo_sources(inputs, frame_ids, motions)
        losses = dict(
            loss_photometric=self._photometric(inputs, disps, src),
            loss_smooth=self._smoothness(inputs['imgs_raw'][:, :, 0], disps))
        if self.pose_loss is not None and motions:
            losses['loss_pose'] = torch.stack(
                [self.pose_loss(m, cam2ego) for m in motions.values()]).mean()
        if self.depth_cons_loss is not None:
            depth = disp_to_depth(disps[0], self.min_depth,
                                  self.max_depth).depth
            losses['loss_depth_cons'] = self.depth_cons_loss(
                depth, inputs['cam2img'][:, :, 0], cam2ego)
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
        return self._predict_disp(inputs, frame_ids)

    def predict(self, inputs: dict, data_samples: SampleList) -> SampleList:
        """Predict metric depth of every camera at input resolution.

        Args:
            inputs (dict): Preprocessed inputs.
            data_samples (list[Det3DDataSample]): One per sample.

        Returns:
            list[Det3DDataSample]: With ``pred_depth = PixelData(depth=
            (N, H, W))`` in metres.
        """
        disp = self._forward(inputs, data_samples)['disp'][0]
        depth = disp_to_depth(disp, self.min_depth, self.max_depth).depth
        for sample, d in zip(data_samples, depth):
            sample.pred_depth = PixelData(depth=d[:, 0])
        return data_samples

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
