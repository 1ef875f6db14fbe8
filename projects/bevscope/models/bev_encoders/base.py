"""The BEV encoder contract: all that ``BEVScope`` may rely on.

Every BEV encoder (BEVFormer, BEVDet, BEVDet4D, ...) subclasses
:class:`BaseBEVEncoder`. The model reads only the attributes and the
forward signature defined here, so an encoder is swapped by config alone.

BEV axes (see :mod:`.bev_grid`): the map ``(B, C, Hb, Wb)`` lies in the
keyframe's LiDAR frame; column ``j`` runs along +x, row ``i`` along +y,
cell centre ``x = x0 + (j + 0.5) * (x1 - x0) / Wb``,
``y = y0 + (i + 0.5) * (y1 - y0) / Hb`` for
``pc_range = [x0, y0, z0, x1, y1, z1]``.
"""
from abc import ABCMeta, abstractmethod
from contextlib import contextmanager
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

from mmdet3d.utils import OptMultiConfig
from mmengine.model import BaseModule, initialize
from torch import Tensor, nn

#: ``init_cfg`` types that load weights: a released detection checkpoint
#: (``official_checkpoints.py``) or mmengine's ``Pretrained`` (e.g. the
#: encoder of a BEVScope detection checkpoint, ``prefix='bev_encoder.'``);
#: they run after every other initialisation, which would overwrite them.
CHECKPOINT_INITS = ('BEVFormerCheckpoint', 'BEVDetCheckpoint', 'Pretrained')


def check_pc_range(name: str, pc_range: Sequence[float]) -> List[float]:
    """Validate ``[x0, y0, z0, x1, y1, z1]`` and return it as floats."""
    if len(pc_range) != 6 or not all(pc_range[i] < pc_range[i + 3]
                                     for i in range(3)):
        raise ValueError(f'{name}: pc_range must be [x0, y0, z0, x1, y1, '
                         f'z1] with x0 < x1, y0 < y1, z0 < z1, got '
                         f'{pc_range}')
    return [float(v) for v in pc_range]


@contextmanager
def eval_mode(*modules: Optional[nn.Module]) -> Iterator[None]:
    """Run a block with the modules in eval mode, then restore each flag.

    Every submodule's ``training`` flag is put back exactly as it was (so a
    BatchNorm frozen by ``norm_eval`` stays frozen).

    Args:
        *modules (nn.Module, optional): Modules to switch; None is skipped.
    """
    flags = [(m, m.training) for module in modules if module is not None
             for m in module.modules()]
    for module in modules:
        if module is not None:
            module.eval()
    try:
        yield
    finally:
        for module, flag in flags:
            module.training = flag


class BaseBEVEncoder(BaseModule, metaclass=ABCMeta):
    """Base class of the BEV encoders (the contract).

    Attributes a model may read:

    - ``in_channels`` (int): channels of every image feature level.
    - ``num_levels`` (int): number of image feature levels (the neck's
      outputs, finest first) that ``forward`` takes.
    - ``out_channels`` (int): channels C of the BEV feature.
    - ``bev_shape`` (tuple[int, int]): ``(Hb, Wb)``.
    - ``pc_range`` (list[float]): metric extent ``[x0, y0, z0, x1, y1,
      z1]`` of the grid in the LiDAR frame; ``cell_size`` the (x, y) size
      of one cell in metres.
    - ``uses_history`` (bool): ``forward`` reads ``history``; the model
      then builds the history frame's state and hands it in.
    - ``state_channels`` (int or None): channels of the state (None when
      the encoder keeps none).

    Args:
        in_channels (int): Channels of the image features.
        num_levels (int): Image feature levels taken.
        out_channels (int): BEV channels.
        bev_shape (Sequence[int]): ``(Hb, Wb)``.
        pc_range (Sequence[float]): ``[x0, y0, z0, x1, y1, z1]``, metres.
        uses_history (bool): Whether forward reads a history state.
        state_channels (int, optional): Channels of the state.
        init_cfg (dict or list[dict], optional): Initialisation config.
    """

    def __init__(self,
                 in_channels: int,
                 num_levels: int,
                 out_channels: int,
                 bev_shape: Sequence[int],
                 pc_range: Sequence[float],
                 uses_history: bool,
                 state_channels: Optional[int] = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(init_cfg=init_cfg)
        name = type(self).__name__
        if len(bev_shape) != 2 or min(bev_shape) < 1:
            raise ValueError(f'{name}: bev_shape must be (Hb, Wb) >= 1, got '
                             f'{tuple(bev_shape)}')
        self.in_channels = int(in_channels)
        self.num_levels = int(num_levels)
        self.out_channels = int(out_channels)
        self.bev_shape = (int(bev_shape[0]), int(bev_shape[1]))
        self.pc_range = check_pc_range(name, pc_range)
        self.uses_history = bool(uses_history)
        self.state_channels = state_channels

    def init_weights(self) -> None:
        """Initialise; a released checkpoint of ``init_cfg`` loads last.

        mmengine applies an ``init_cfg`` before the children's own
        initialisation (only its ``Pretrained`` type after), which would
        overwrite what a ``BEVFormerCheckpoint`` / ``BEVDetCheckpoint``
        loaded, and an encoder's own draws in :meth:`init_own_weights`
        (BEVFormer's level and camera embeddings, its attentions) would
        overwrite a ``Pretrained`` too; they are taken out,
        :meth:`init_own_weights` runs, then they load.
        """
        given = self.init_cfg
        cfgs = [given] if isinstance(given, dict) else list(given or [])
        loads = [c for c in cfgs if c.get('type') in CHECKPOINT_INITS]
        self.init_cfg = [c for c in cfgs if c not in loads] or None
        try:
            self.init_own_weights()
        finally:
            self.init_cfg = given
        for cfg in loads:
            initialize(self, cfg)

    def init_own_weights(self) -> None:
        """Initialise without a released checkpoint (mmengine's way)."""
        BaseModule.init_weights(self)

    @property
    def bev_h(self) -> int:
        """BEV rows Hb (along LiDAR y)."""
        return self.bev_shape[0]

    @property
    def bev_w(self) -> int:
        """BEV columns Wb (along LiDAR x)."""
        return self.bev_shape[1]

    @property
    def cell_size(self) -> Tuple[float, float]:
        """(x, y) size of one BEV cell in metres."""
        x0, y0, _, x1, y1, _ = self.pc_range
        return (x1 - x0) / self.bev_w, (y1 - y0) / self.bev_h

    def check_inputs(self,
                     mlvl_feats: List[Tensor],
                     lidar2img: Tensor,
                     history: Optional[Tensor] = None,
                     curr2prev: Optional[Tensor] = None) -> None:
        """Raise a ValueError naming the first input that does not fit."""
        name = type(self).__name__
        if len(mlvl_feats) != self.num_levels:
            raise ValueError(f'{name}: mlvl_feats has {len(mlvl_feats)} '
                             f'levels, num_levels is {self.num_levels}')
        batch_cams = tuple(mlvl_feats[0].shape[:2])
        for level, feat in enumerate(mlvl_feats):
            if (feat.dim() != 5 or tuple(feat.shape[:2]) != batch_cams
                    or feat.shape[2] != self.in_channels):
                raise ValueError(f'{name}: mlvl_feats[{level}] has shape '
                                 f'{tuple(feat.shape)}, expected (B, N, '
                                 f'{self.in_channels}, H, W) with (B, N) = '
                                 f'{batch_cams}')
        if tuple(lidar2img.shape) != batch_cams + (4, 4):
            raise ValueError(f'{name}: lidar2img has shape '
                             f'{tuple(lidar2img.shape)}, expected '
                             f'{batch_cams + (4, 4)}')
        if history is None:
            return
        batch = batch_cams[0]
        state = (batch, self.state_channels, *self.bev_shape)
        if tuple(history.shape) != state:
            raise ValueError(f'{name}: history has shape '
                             f'{tuple(history.shape)}, expected {state}')
        if curr2prev is None or tuple(curr2prev.shape) != (batch, 4, 4):
            shape = None if curr2prev is None else tuple(curr2prev.shape)
            raise ValueError(f'{name}: history needs curr2prev of shape '
                             f'({batch}, 4, 4), got {shape}')

    @abstractmethod
    def forward(self,
                mlvl_feats: List[Tensor],
                lidar2img: Tensor,
                img_shape: Tuple[int, int],
                history: Optional[Tensor] = None,
                curr2prev: Optional[Tensor] = None) -> Dict[str, Tensor]:
        """Build the BEV feature of the current frame.

        Args:
            mlvl_feats (list[Tensor]): ``num_levels`` image features, each
                (B, N, C_in, H_l, W_l), finest first.
            lidar2img (Tensor): ``lidar2img``, (B, N, 4, 4), the frame's
                LiDAR frame -> pixels of the network input.
            img_shape (tuple[int, int]): ``(H, W)`` of the network input.
            history (Tensor, optional): ``state`` of the history frame,
                (B, state_channels, Hb, Wb), in that frame's own LiDAR
                frame. Defaults to None (no history).
            curr2prev (Tensor, optional): ``curr2prev``, (B, 4, 4), this
                LiDAR frame -> the history's LiDAR frame; required with
                ``history``. Defaults to None.

        Returns:
            dict[str, Tensor]: ``bev`` (B, out_channels, Hb, Wb) and
            ``state`` (B, state_channels, Hb, Wb) to hand to a later frame
            as its ``history``, or None.
        """


def check_encoder_inputs(encoder: nn.Module, neck: Optional[nn.Module],
                         stage_channels: Sequence[int]) -> None:
    """Raise unless the image features are what the encoder takes.

    Args:
        encoder (nn.Module): The model's BEV encoder; must be a
            :class:`BaseBEVEncoder`.
        neck (nn.Module, optional): The image neck (it must state
            ``num_outs`` and ``out_channels``, as mmdet.FPN); None feeds
            the backbone stages themselves.
        stage_channels (Sequence[int]): Channels of the backbone stages.

    Raises:
        TypeError: For an encoder or a neck outside the contract.
        ValueError: Naming the levels or channels that disagree.
    """
    if not isinstance(encoder, BaseBEVEncoder):
        raise TypeError(f'BEVScope: bev_encoder must be a BaseBEVEncoder '
                        f'(the contract of models/bev_encoders/base.py), '
                        f'got {type(encoder).__name__}')
    name = type(encoder).__name__
    if neck is None:
        given, what = list(stage_channels), 'the backbone stages'
    else:
        num = getattr(neck, 'num_outs', None)
        channels = getattr(neck, 'out_channels', None)
        if num is None or channels is None:
            raise TypeError(f'BEVScope: img_neck '
                            f'{type(neck).__name__} must state num_outs '
                            f'and out_channels (as mmdet.FPN)')
        given, what = [channels] * num, 'img_neck'
    if len(given) != encoder.num_levels:
        raise ValueError(f'BEVScope: {what} give {len(given)} feature '
                         f'levels (img_neck.num_outs), {name} takes '
                         f'num_levels={encoder.num_levels}')
    if any(c != encoder.in_channels for c in given):
        raise ValueError(f'BEVScope: {what} give {given} channels '
                         f'(img_neck.out_channels), {name} takes '
                         f'in_channels={encoder.in_channels}')
