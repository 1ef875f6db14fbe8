"""Monodepth2-style pose network for surround cameras (paper Eq. 1, G).

A ResNet encoder reads the 6-channel concatenation of a camera's target and
source image, a small convolutional decoder regresses axis-angle (scaled
by 0.01 as in Monodepth2) and translation (scaled by ``translation_scale``:
Monodepth2's 0.01 by default, metres, 1.0, in the BEVScope configs). Three
modes:

* ``per_camera``: one motion per camera, trained with PoseConsistencyLoss.
* ``joint`` (SurroundDepth): the encoder features are averaged over the
  cameras, the decoder gives one ego motion ``T`` in the ego frame and camera
  ``i`` moves by ``E_i^-1 T E_i`` (``E_i = cam2ego``), so all cameras agree by
  construction.
* ``rig``: each camera's motion is predicted in its own frame, as in
  ``per_camera`` (the image flow of a camera maps to its own motion the same
  way for every camera), taken to the ego frame (``E_i P_i E_i^-1``, paper
  Eq. 8's ``P_i^ego``), averaged over the cameras (axis-angle and
  translation) and mapped back to every camera: Eq. 8's agreement as a
  constraint, with every camera's photometric error reaching every
  camera's estimate (:func:`rig_average`).

The pair is fed in temporal order: for a source before the target the input
is (I_s, I_t) and the predicted motion is inverted (Monodepth2), so the
output is always ``T_src_from_tgt``.
"""
from typing import Dict, Optional

import torch
from mmdet3d.registry import MODELS
from mmdet3d.utils import ConfigType, OptMultiConfig
from mmengine.model import BaseModule
from mmengine.runner.checkpoint import CheckpointLoader, load_state_dict
from torch import Tensor, nn

from .geometry import (at_least_fp32, conjugate, inverse, mat_to_pose_vec,
                       no_autocast, pose_vec_to_mat)

POSE_MODES = ('per_camera', 'joint', 'rig')


def rig_average(cam_motion: Tensor, cam2ego: Tensor) -> Tensor:
    """One rigid rig motion from every camera's: the mean in the ego frame.

    ``P_i^ego = E_i P_i E_i^-1`` per camera, the mean ``T`` of their
    axis-angle vectors and translations (the motions between adjacent
    frames are small rotations, where the mean of the vectors agrees with
    the rotation average to first order in the angles), and each camera's
    ``E_i^-1 T E_i``. Motions that already agree come back unchanged.

    Args:
        cam_motion (Tensor): (B, N, 4, 4) each camera's motion in its own
            frame.
        cam2ego (Tensor): (B, N, 4, 4) camera -> ego ``E``.

    Returns:
        Tensor: (B, N, 4, 4) the cameras' motions under the mean ego
        motion, at least float32.
    """
    with no_autocast(cam_motion):
        cam2ego = at_least_fp32(cam2ego)
        ego = conjugate(at_least_fp32(cam_motion), cam2ego)
        rot, trans = mat_to_pose_vec(ego)
        mean = pose_vec_to_mat(
            rot.mean(1, keepdim=True), trans.mean(1, keepdim=True))
        return conjugate(mean.expand_as(ego), inverse(cam2ego))


@MODELS.register_module()
class SurroundPoseNet(BaseModule):
    """Pose encoder/decoder on (I_t, I_s) image pairs of every camera.

    Args:
        encoder (dict): Config of the encoder, built by MODELS, taking
            ``2 * 3`` input channels and returning a tuple whose last element
            is the deepest feature, e.g. ``dict(type='mmdet.ResNet',
            depth=18, in_channels=6, out_indices=(3, ))``.
        encoder_channels (int): Channels of the encoder's last feature.
            Defaults to 512.
        pose_mode (str): ``'per_camera'``, ``'joint'`` or ``'rig'``.
            Defaults to 'per_camera'.
        dec_channels (int): Decoder width. Defaults to 256.
        output_scale (float): Factor on the raw 6-DoF output (Monodepth2's
            0.01, which keeps initial motions small). Defaults to 0.01.
        translation_scale (float, optional): Factor on the raw translation
            instead of ``output_scale``. Monodepth2's 0.01 suits a world
            without metric scale, where depth and translation shrink
            together; with a metric cue (the spatial views) the net must
            output metres, ~0.5-1 m between 12 Hz sweeps, i.e. raw values
            of 50-100 at 0.01, which Adam's steps of about the learning
            rate take 10^5 steps to reach. Defaults to None
            (``output_scale``).
        pretrained (str, optional): 3-channel ImageNet checkpoint for the
            encoder (e.g. ``'torchvision://resnet18'``); its first conv is
            repeated over the two images and halved, as in Monodepth2.
            Defaults to None.
        init_cfg (dict or list[dict], optional): Initialization config.
    """

    def __init__(self,
                 encoder: ConfigType,
                 encoder_channels: int = 512,
                 pose_mode: str = 'per_camera',
                 dec_channels: int = 256,
                 output_scale: float = 0.01,
                 translation_scale: Optional[float] = None,
                 pretrained: Optional[str] = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if pose_mode not in POSE_MODES:
            raise ValueError(f'pose_mode must be one of {POSE_MODES}, got '
                             f'{pose_mode!r}')
        self.pose_mode = pose_mode
        self.output_scale = output_scale
        self.translation_scale = (
            output_scale if translation_scale is None else translation_scale)
        self.pretrained = pretrained
        self.encoder = MODELS.build(encoder)
        self.decoder = nn.Sequential(
            nn.Conv2d(encoder_channels, dec_channels, 1), nn.ReLU(True),
            nn.Conv2d(dec_channels, dec_channels, 3, padding=1), nn.ReLU(True),
            nn.Conv2d(dec_channels, dec_channels, 3, padding=1), nn.ReLU(True),
            nn.Conv2d(dec_channels, 6, 1))

    def init_weights(self) -> None:
        """Initialise, then load the 3-channel checkpoint into the encoder."""
        super().init_weights()
        if self.pretrained is None:
            return
        ckpt = CheckpointLoader.load_checkpoint(
            self.pretrained, map_location='cpu')
        state = dict(ckpt.get('state_dict', ckpt))
        conv1 = state.get('conv1.weight')
        in_ch = self.encoder.conv1.in_channels
        if conv1 is None or in_ch % conv1.shape[1]:
            raise ValueError(f'{self.pretrained} has no conv1.weight with a '
                             f'channel count dividing {in_ch}')
        reps = in_ch // conv1.shape[1]
        state['conv1.weight'] = torch.cat([conv1] * reps, dim=1) / reps
        load_state_dict(self.encoder, state, strict=False, logger='current')

    def forward(self, target: Tensor, source: Tensor, frame_id: int,
                cam2ego: Tensor) -> Dict[str, Tensor]:
        """Predict the motion of every camera from target to source frame.

        Args:
            target (Tensor): Target images, normalised, (B, N, 3, H, W).
            source (Tensor): Source images, normalised, (B, N, 3, H, W).
            frame_id (int): Source frame id relative to the target (non-zero;
                negative = earlier).
            cam2ego (Tensor): Camera -> ego extrinsics ``E``, (B, N, 4, 4);
                used by the ``joint`` and ``rig`` modes.

        Returns:
            dict: ``cam_T_cam``: ``T_src_from_tgt`` of each camera in its own
            frame, (B, N, 4, 4); ``axisangle`` and ``translation``: the raw
            prediction, (B, N, 3) (joint mode: (B, 1, 3), in the ego frame).
        """
        if frame_id == 0:
            raise ValueError('SurroundPoseNet needs a source frame id != 0')
        b, n = target.shape[:2]
        pair = (source, target) if frame_id < 0 else (target, source)
        feat = self.encoder(torch.cat(pair, dim=2).flatten(0, 1))[-1]
        feat = feat.view(b, n, *feat.shape[1:])
        if self.pose_mode == 'joint':
            feat = feat.mean(dim=1, keepdim=True)
        out = self.decoder(feat.flatten(0, 1)).mean(dim=(2, 3))
        # Motions in float32 with autocast off (a bf16 network's output is
        # promoted): they feed the warps.
        out = at_least_fp32(out.view(b, -1, 6))
        axisangle = self.output_scale * out[..., :3]
        translation = self.translation_scale * out[..., 3:]
        with no_autocast(out):
            motion = pose_vec_to_mat(
                axisangle, translation, invert=frame_id < 0)
            if self.pose_mode == 'joint':
                # Ego motion T (ego frame) -> camera i: E_i^-1 T E_i.
                motion = conjugate(
                    motion.expand(b, n, 4, 4), inverse(at_least_fp32(cam2ego)))
            elif self.pose_mode == 'rig':
                motion = rig_average(motion, cam2ego)
        return dict(
            cam_T_cam=motion, axisangle=axisangle, translation=translation)
