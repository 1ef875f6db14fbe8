"""ScopeHead: image-BEV fusion and a Monodepth2-style disparity decoder.

Paper Eq. 2-4. For every fused scale ``k`` the image features of the ``N``
cameras are brought to a small token grid by a depthwise-separable
convolution, the BEV feature is cut into ``P x P`` patches and embedded to
the scale's channel count, image tokens (with a learned position and camera
embedding) and BEV tokens (with a learned position embedding) pass ``Z``
pre-norm self-attention layers, the BEV tokens are dropped and the image
tokens are upsampled and added back to the scale's feature map (residual).
A Monodepth2-style decoder turns the fused scales into sigmoid disparity at
four scales.
"""
from typing import Dict, List, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmdet3d.utils import OptMultiConfig
from mmengine.model import BaseModule
from torch import Tensor, nn

from .bev_rays import BEVRayReader, ray_depths

Grid = Tuple[int, int]  # (rows, columns)


class FusionLayer(nn.Module):
    """Pre-norm transformer layer (Eq. 4) on a token sequence.

    Args:
        embed_dims (int): Token width C.
        num_heads (int): Attention heads; must divide ``embed_dims``.
        mlp_ratio (float): Hidden width of the MLP relative to ``embed_dims``.
            Defaults to 2.0.
        dropout (float): Dropout on attention weights and the MLP.
            Defaults to 0.0.
    """

    def __init__(self,
                 embed_dims: int,
                 num_heads: int,
                 mlp_ratio: float = 2.0,
                 dropout: float = 0.0) -> None:
        super().__init__()
        if embed_dims % num_heads:
            raise ValueError(f'embed_dims={embed_dims} is not divisible by '
                             f'num_heads={num_heads}')
        self.num_heads = num_heads
        self.dropout = dropout
        self.norm1 = nn.LayerNorm(embed_dims)
        self.qkv = nn.Linear(embed_dims, 3 * embed_dims)
        self.proj = nn.Linear(embed_dims, embed_dims)
        self.norm2 = nn.LayerNorm(embed_dims)
        hidden = int(embed_dims * mlp_ratio)
        self.mlp = nn.Sequential(
            nn.Linear(embed_dims, hidden), nn.GELU(), nn.Dropout(dropout),
            nn.Linear(hidden, embed_dims), nn.Dropout(dropout))

    def _qkv(self, x: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
        """Queries, keys and values, each (B, heads, L, C / heads)."""
        b, length, c = x.shape
        qkv = self.qkv(self.norm1(x)).view(b, length, 3, self.num_heads,
                                           c // self.num_heads)
        return qkv.permute(2, 0, 3, 1, 4).unbind(0)

    def attention_weights(self, x: Tensor) -> Tensor:
        """The attention :meth:`forward` applies, with an explicit softmax.

        For diagnosis (``BEVDiagnosticsHook``); ``forward`` runs the fused
        ``scaled_dot_product_attention`` and never forms these weights.
        Without attention dropout (as in eval mode).

        Args:
            x (Tensor): Tokens, (B, L, C), the layer's input.

        Returns:
            Tensor: (B, heads, L, L) weights, each query's row summing to 1.
        """
        q, k, _ = self._qkv(x)
        return (q @ k.transpose(-2, -1) * q.shape[-1]**-0.5).softmax(-1)

    def forward(self, x: Tensor) -> Tensor:
        """Apply attention and MLP with residuals.

        Args:
            x (Tensor): Tokens, (B, L, C).

        Returns:
            Tensor: Tokens, (B, L, C).
        """
        b, length, c = x.shape
        q, k, v = self._qkv(x)
        attn = F.scaled_dot_product_attention(
            q, k, v, dropout_p=self.dropout if self.training else 0.0)
        x = x + self.proj(attn.transpose(1, 2).reshape(b, length, c))
        return x + self.mlp(self.norm2(x))


class ScaleFusion(nn.Module):
    """Image-BEV fusion for one scale (Eq. 3-4).

    Args:
        in_channels (int): Channels C_k of the scale's image feature.
        grid (tuple[int, int]): Token grid (h, w) per camera.
        num_cams (int): Size of the camera-index embedding table.
        num_layers (int): Fusion layers Z.
        head_dims (int): Channels per attention head.
        mlp_ratio (float): MLP width ratio of the fusion layers.
        bev_channels (int, optional): BEV channels; None for camera-only
            fusion.
        bev_tokens (tuple[int, int], optional): BEV token grid
            (Hb / P, Wb / P); None for camera-only fusion.
        patch_size (int): BEV patch size P.
        patch_embed (bool): True: ViT patch embedding (Conv2d with
            kernel = stride = P). False: average-pool the BEV to the same
            token grid and project every cell with a 1x1 conv (Table 5).
    """

    def __init__(self, in_channels: int, grid: Grid, num_cams: int,
                 num_layers: int, head_dims: int, mlp_ratio: float,
                 bev_channels: Optional[int], bev_tokens: Optional[Grid],
                 patch_size: int, patch_embed: bool) -> None:
        super().__init__()
        self.grid = tuple(grid)
        self.bev_tokens = bev_tokens
        self.patch_embed = patch_embed
        # Depthwise-separable conv; the pointwise part is applied after the
        # adaptive pooling (both are linear, so the order does not change
        # the result and the 1x1 conv runs on the small grid).
        self.depthwise = nn.Conv2d(
            in_channels, in_channels, 3, padding=1, groups=in_channels)
        self.pointwise = nn.Sequential(
            nn.Conv2d(in_channels, in_channels, 1),
            nn.BatchNorm2d(in_channels), nn.ReLU(inplace=True))
        num_img = self.grid[0] * self.grid[1]
        self.img_pos = nn.Parameter(torch.zeros(1, 1, num_img, in_channels))
        self.cam_embed = nn.Parameter(torch.zeros(1, num_cams, 1, in_channels))
        if bev_channels is not None:
            if patch_embed:
                self.bev_embed = nn.Conv2d(
                    bev_channels,
                    in_channels,
                    kernel_size=patch_size,
                    stride=patch_size)
            else:
                self.bev_embed = nn.Conv2d(bev_channels, in_channels, 1)
            self.bev_pos = nn.Parameter(
                torch.zeros(1, bev_tokens[0] * bev_tokens[1], in_channels))
        num_heads = max(1, in_channels // head_dims)
        self.layers = nn.ModuleList(
            FusionLayer(in_channels, num_heads, mlp_ratio)
            for _ in range(num_layers))
        self.norm = nn.LayerNorm(in_channels)
        embeds = [self.img_pos, self.cam_embed]
        if bev_channels is not None:
            embeds.append(self.bev_pos)
        for param in embeds:
            nn.init.trunc_normal_(param, std=0.02)

    @property
    def num_bev_tokens(self) -> int:
        """BEV tokens appended after the image tokens (0: camera-only)."""
        return 0 if self.bev_tokens is None else (self.bev_tokens[0] *
                                                  self.bev_tokens[1])

    def embed_bev(self, bev: Tensor) -> Tensor:
        """Turn the BEV feature into tokens with position embedding.

        Args:
            bev (Tensor): BEV feature, (B, C_bev, Hb, Wb).

        Returns:
            Tensor: BEV tokens, (B, Hb / P * Wb / P, C_k).
        """
        if not self.patch_embed:
            bev = F.adaptive_avg_pool2d(bev, self.bev_tokens)
        tokens = self.bev_embed(bev).flatten(2).transpose(1, 2)
        return tokens + self.bev_pos

    def forward(self, feat: Tensor, bev: Optional[Tensor]) -> Tensor:
        """Fuse one scale.

        Args:
            feat (Tensor): Image features, (B, N, C_k, H_k, W_k).
            bev (Tensor, optional): BEV feature, (B, C_bev, Hb, Wb), or None
                for camera-only fusion.

        Returns:
            Tensor: Fused image features, (B, N, C_k, H_k, W_k).
        """
        b, n, c, h, w = feat.shape
        if n > self.cam_embed.shape[1]:
            raise ValueError(f'ScopeHead got {n} cameras but its camera '
                             f'embedding has {self.cam_embed.shape[1]} '
                             '(num_cams)')
        x = self.depthwise(feat.flatten(0, 1))
        x = self.pointwise(F.adaptive_avg_pool2d(x, self.grid))
        tokens = x.view(b, n, c, -1).transpose(2, 3)
        tokens = tokens + self.img_pos + self.cam_embed[:, :n]
        tokens = tokens.flatten(1, 2)
        num_img = tokens.shape[1]
        if bev is not None:
            tokens = torch.cat([tokens, self.embed_bev(bev)], dim=1)
        for layer in self.layers:
            tokens = layer(tokens)
        img_tokens = self.norm(tokens[:, :num_img])
        img_tokens = img_tokens.view(b * n, *self.grid, c).permute(0, 3, 1, 2)
        up = F.interpolate(
            img_tokens, size=(h, w), mode='bilinear', align_corners=False)
        return feat + up.view(b, n, c, h, w)


class ConvELU(nn.Sequential):
    """3x3 reflection-padded convolution followed by ELU (Monodepth2)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__(
            nn.ReflectionPad2d(1), nn.Conv2d(in_channels, out_channels, 3),
            nn.ELU(inplace=True))


@MODELS.register_module()
class ScopeHead(BaseModule):
    """BEVScope depth head: image-BEV fusion and disparity decoder.

    The decoder follows Monodepth2: starting from the coarsest feature, each
    step is conv, nearest x2 upsampling, concatenation with the next finer
    encoder feature and conv; a sigmoid 3x3 conv gives disparity at scales
    0..3 (1, 1/2, 1/4, 1/8 of the input). The encoder features are expected
    at strides 2, 4, 8, 16, 32 (ResNet stem and its four stages).

    Args:
        in_channels (Sequence[int]): Channels of the encoder features, finest
            first, e.g. ``[64, 64, 128, 256, 512]`` for ResNet18/34.
        num_cams (int): Number of cameras (size of the camera embedding).
        bev_channels (int, optional): Channels of the BEV feature. Required
            when ``use_bev``.
        bev_shape (tuple[int, int], optional): (Hb, Wb) of the BEV feature.
            Required when ``use_bev``.
        use_bev (bool): Fuse BEV tokens. False gives camera-only fusion (the
            SurroundDepth-like ablation). Defaults to True.
        patch_embed (bool): BEV tokens by ViT patch embedding. False
            average-pools the BEV to the same token grid and projects each
            cell with a 1x1 conv, so token count and cost are the same and
            only the learned P x P embedding differs (paper Table 5).
            Defaults to True.
        patch_size (int): BEV patch size P; must divide Hb and Wb.
            Defaults to 20.
        grid (tuple[int, int]): Token grid (h, w) per camera and scale.
            Defaults to (10, 15) (the paper's 15x10, W x H).
        fusion_levels (Sequence[int], optional): Indices into ``in_channels``
            of the fused scales. Defaults to None (all).
        num_layers (int): Fusion layers Z per scale. Defaults to 8.
        head_dims (int): Channels per attention head. Defaults to 32.
        mlp_ratio (float): MLP width ratio in the fusion layers.
            Defaults to 2.0.
        dec_channels (Sequence[int]): Decoder channels, finest first.
            Defaults to (16, 32, 64, 128, 256).
        num_scales (int): Output scales. Defaults to 4.
        disp_init (float, optional): Initial sigmoid disparity in (0, 1):
            the bias of the disparity convolutions is set to its logit, so
            training starts at that depth instead of the sigmoid's 0.5
            (0.2 m for a 0.1-80 m range, where no neighbouring views
            overlap). Defaults to None (PyTorch's initialisation).
        ray_samples (int): K > 0 also reads the BEV along every feature
            pixel's camera ray at each fused scale: the BEV sampled at K
            depths, log-spaced over ``ray_range``, through a 1x1 conv, added
            to the feature (:mod:`.bev_rays`; not in the paper, the
            project's remedy for a head that ignores its BEV tokens). Needs
            ``bev_range`` and ``lidar2img`` in :meth:`forward`. Defaults to
            0 (the paper's head: BEV tokens only).
        ray_range (tuple[float, float]): Nearest and farthest ray depth,
            metres. Defaults to (1.0, 60.0).
        bev_range (Sequence[float], optional): The BEV's metric extent
            ``[x0, y0, z0, x1, y1, z1]`` (the encoder's ``pc_range``; the
            detector fills it in). Defaults to None.
        init_cfg (dict or list[dict], optional): Initialization config.
    """

    def __init__(self,
                 in_channels: Sequence[int],
                 num_cams: int,
                 bev_channels: Optional[int] = None,
                 bev_shape: Optional[Tuple[int, int]] = None,
                 use_bev: bool = True,
                 patch_embed: bool = True,
                 patch_size: int = 20,
                 grid: Tuple[int, int] = (10, 15),
                 fusion_levels: Optional[Sequence[int]] = None,
                 num_layers: int = 8,
                 head_dims: int = 32,
                 mlp_ratio: float = 2.0,
                 dec_channels: Sequence[int] = (16, 32, 64, 128, 256),
                 num_scales: int = 4,
                 disp_init: Optional[float] = None,
                 ray_samples: int = 0,
                 ray_range: Tuple[float, float] = (1.0, 60.0),
                 bev_range: Optional[Sequence[float]] = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if disp_init is not None and not 0 < disp_init < 1:
            raise ValueError(f'disp_init must be in (0, 1), got {disp_init}')
        self.disp_init = disp_init
        if len(dec_channels) != len(in_channels):
            raise ValueError(f'dec_channels {tuple(dec_channels)} and '
                             f'in_channels {tuple(in_channels)} differ in '
                             'length')
        if not 1 <= num_scales <= len(in_channels):
            raise ValueError(f'num_scales={num_scales} must be in '
                             f'[1, {len(in_channels)}]')
        self.in_channels = list(in_channels)
        self.use_bev = use_bev
        self.num_scales = num_scales
        bev_tokens = None
        if use_bev:
            if bev_channels is None or bev_shape is None:
                raise ValueError('ScopeHead with use_bev=True needs '
                                 'bev_channels and bev_shape')
            if bev_shape[0] % patch_size or bev_shape[1] % patch_size:
                raise ValueError(f'BEV shape {tuple(bev_shape)} is not '
                                 f'divisible by patch_size={patch_size}')
            bev_tokens = (bev_shape[0] // patch_size,
                          bev_shape[1] // patch_size)
            self.bev_shape = tuple(bev_shape)
        if fusion_levels is None:
            fusion_levels = range(len(in_channels))
        self.fusion_levels = [int(i) for i in fusion_levels]
        fusion = dict(
            grid=grid,
            num_cams=num_cams,
            num_layers=num_layers,
            head_dims=head_dims,
            mlp_ratio=mlp_ratio,
            bev_channels=bev_channels if use_bev else None,
            bev_tokens=bev_tokens,
            patch_size=patch_size,
            patch_embed=patch_embed)
        self.fusions = nn.ModuleDict()
        for i in self.fusion_levels:
            self.fusions[str(i)] = ScaleFusion(self.in_channels[i], **fusion)
        self.ray_readers = None
        if ray_samples and use_bev:
            if bev_range is None:
                raise ValueError('ScopeHead with ray_samples needs bev_range '
                                 '(the BEV encoder\'s pc_range)')
            depths = ray_depths(ray_samples, *ray_range)
            self.ray_readers = nn.ModuleDict({
                str(i):
                BEVRayReader(bev_channels, self.in_channels[i], depths,
                             bev_range)
                for i in self.fusion_levels
            })
        num_levels = len(in_channels)
        self.upconvs0 = nn.ModuleList()
        self.upconvs1 = nn.ModuleList()
        for i in range(num_levels):
            last = i == num_levels - 1
            c_in = self.in_channels[-1] if last else dec_channels[i + 1]
            self.upconvs0.append(ConvELU(c_in, dec_channels[i]))
            c_skip = self.in_channels[i - 1] if i > 0 else 0
            self.upconvs1.append(
                ConvELU(dec_channels[i] + c_skip, dec_channels[i]))
        self.disp_convs = nn.ModuleList(
            nn.Sequential(
                nn.ReflectionPad2d(1), nn.Conv2d(dec_channels[s], 1, 3))
            for s in range(num_scales))
        self._init_disp_bias()

    def _init_disp_bias(self) -> None:
        """Set the disparity biases to ``logit(disp_init)``."""
        if self.disp_init is None:
            return
        logit = torch.logit(torch.tensor(self.disp_init)).item()
        for conv in self.disp_convs:
            nn.init.constant_(conv[1].bias, logit)

    def init_weights(self) -> None:
        """Apply ``init_cfg``, then the disparity bias."""
        super().init_weights()
        self._init_disp_bias()

    def fuse(self,
             img_feats: List[Tensor],
             bev_feat: Optional[Tensor],
             lidar2img: Optional[Tensor] = None) -> List[Tensor]:
        """Image-BEV fusion of the selected scales (Eq. 2-4).

        Args:
            img_feats (list[Tensor]): Encoder features, finest first, each
                (B, N, C_k, H_k, W_k); the first at stride 2.
            bev_feat (Tensor, optional): BEV feature, (B, C_bev, Hb, Wb).
            lidar2img (Tensor, optional): (B, N, 4, 4) LiDAR frame -> input
                pixels; needed with ``ray_samples``.

        Returns:
            list[Tensor]: Features of the same shapes, fused ones replaced.
        """
        if self.use_bev:
            if bev_feat is None:
                raise ValueError('ScopeHead(use_bev=True) needs a BEV feature')
            if tuple(bev_feat.shape[-2:]) != self.bev_shape:
                raise ValueError(
                    f'BEV feature of shape {tuple(bev_feat.shape[-2:])} but '
                    f'ScopeHead was built for bev_shape={self.bev_shape}')
        else:
            bev_feat = None
        if bev_feat is not None and self.ray_readers is not None:
            if lidar2img is None:
                raise ValueError('ScopeHead with ray_samples needs lidar2img')
            img_shape = (2 * img_feats[0].shape[-2],
                         2 * img_feats[0].shape[-1])
        feats = list(img_feats)
        for i in self.fusion_levels:
            feats[i] = self.fusions[str(i)](feats[i], bev_feat)
            if bev_feat is not None and self.ray_readers is not None:
                feats[i] = self.ray_readers[str(i)](feats[i], bev_feat,
                                                    lidar2img, img_shape)
        return feats

    def decode(self, feats: List[Tensor]) -> List[Tensor]:
        """Monodepth2 decoder on per-camera features.

        Args:
            feats (list[Tensor]): Features, finest first, each
                (B * N, C_k, H_k, W_k) at strides 2, 4, 8, ...

        Returns:
            list[Tensor]: Sigmoid disparity per scale s = 0..num_scales-1,
            each (B * N, 1, H / 2**s, W / 2**s).
        """
        disps = [None] * self.num_scales
        x = feats[-1]
        for i in range(len(feats) - 1, -1, -1):
            x = F.interpolate(
                self.upconvs0[i](x), scale_factor=2, mode='nearest')
            if i > 0:
                x = torch.cat([x, feats[i - 1]], dim=1)
            x = self.upconvs1[i](x)
            if i < self.num_scales:
                disps[i] = torch.sigmoid(self.disp_convs[i](x))
        return disps

    def forward(self,
                img_feats: List[Tensor],
                bev_feat: Optional[Tensor] = None,
                lidar2img: Optional[Tensor] = None) -> Dict[str, List[Tensor]]:
        """Predict disparity for every camera.

        Args:
            img_feats (list[Tensor]): Encoder features, finest (stride 2)
                first, each (B, N, C_k, H_k, W_k).
            bev_feat (Tensor, optional): BEV feature, (B, C_bev, Hb, Wb).
                Ignored when ``use_bev`` is False.
            lidar2img (Tensor, optional): (B, N, 4, 4) LiDAR frame -> input
                pixels, for ``ray_samples``. Defaults to None.

        Returns:
            dict: ``disp``: list over scales s of sigmoid disparity,
            (B, N, 1, H / 2**s, W / 2**s) with (H, W) = 2 * (H_0, W_0).
        """
        if len(img_feats) != len(self.in_channels):
            raise ValueError(f'ScopeHead expects {len(self.in_channels)} '
                             f'feature levels, got {len(img_feats)}')
        b, n = img_feats[0].shape[:2]
        for level, (feat, c) in enumerate(zip(img_feats, self.in_channels)):
            if feat.shape[2] != c:
                raise ValueError(f'feature level {level} has {feat.shape[2]} '
                                 f'channels, ScopeHead expects {c}')
            finer = img_feats[level - 1].shape[-2:]
            if level and feat.shape[-2:] != (finer[0] // 2, finer[1] // 2):
                raise ValueError(
                    'ScopeHead needs each feature level at half the previous '
                    f'one; level {level} is {tuple(feat.shape[-2:])} after '
                    f'{tuple(finer)} (input size must be divisible by 32)')
        feats = self.fuse(img_feats, bev_feat, lidar2img)
        disps = self.decode([f.flatten(0, 1) for f in feats])
        return dict(disp=[d.view(b, n, *d.shape[1:]) for d in disps])


def fit_depth_head(cfg: dict,
                   in_channels: Sequence[int],
                   num_cams: int,
                   bev_encoder: Optional[nn.Module] = None,
                   disp_init: Optional[float] = None) -> dict:
    """A ScopeHead config with what the model's other parts state.

    The channels come from the backbone, the camera count from the
    model's cameras and the BEV's channels, shape and extent from the
    encoder, so a config never states one of them twice.

    Args:
        cfg (dict): The ``depth_head`` config.
        in_channels (Sequence[int]): The image features' channels, finest
            (the stem's) first.
        num_cams (int): The model's camera count.
        bev_encoder (nn.Module, optional): The BEV encoder
            (``out_channels``, ``bev_shape``, ``pc_range``); None gives
            camera-only fusion. Defaults to None.
        disp_init (float, optional): The untrained disparity. Defaults to
            None (ScopeHead's).

    Returns:
        dict: The config to build.

    Raises:
        ValueError: Where ``cfg`` sets ``use_bev`` against the encoder.
    """
    head = dict(
        in_channels=list(in_channels),
        num_cams=num_cams,
        use_bev=bev_encoder is not None)
    if disp_init is not None:
        head['disp_init'] = disp_init
    if bev_encoder is not None:
        head.update(
            bev_channels=bev_encoder.out_channels,
            bev_shape=bev_encoder.bev_shape,
            bev_range=bev_encoder.pc_range)
    if cfg.get('use_bev', head['use_bev']) != head['use_bev']:
        raise ValueError('BEVScope: depth_head.use_bev must match whether '
                         'a bev_encoder is given (set bev_encoder=None '
                         'for camera-only fusion)')
    return dict(head, **cfg)
