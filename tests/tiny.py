"""Tiny model settings shared by the tests.

Importable as ``tiny`` from every test (``tests/`` is on ``sys.path``, as
the folder of the root ``conftest.py``). Everything here is a function or a
constant that the caller copies, so no test changes another's settings;
``window_ssim`` is the explicit-window SSIM that the SSIM tests and the CPU
kernel's tests compare against; :func:`build` builds a model seeded;
:func:`load_tool` imports a script of ``tools/`` (for its ``main``);
:func:`plugin_imports` reads which plugin folders a module imports (the
package-layer tests).
"""
import ast
import copy
import importlib.util
from pathlib import Path

import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / 'configs'
PACKAGE = ROOT / 'projects' / 'bevscope'
#: ResNet-18 layout at 1/8 of the channels.
RESNET = dict(type='mmdet.ResNet', depth=18, base_channels=8, norm_eval=False)
#: The BEV of the tiny rigs: 40 m x 40 m around the ego car.
PC_RANGE = [-20., -20., -2., 20., 20., 4.]


def bevformer(**kwargs) -> dict:
    """A one-layer BEVFormer encoder (16 channels, 8x8 BEV, one level)."""
    cfg = dict(
        type='BEVFormerEncoder',
        embed_dims=16,
        bev_h=8,
        bev_w=8,
        pc_range=list(PC_RANGE),
        num_layers=1,
        num_heads=2,
        num_levels=1,
        num_points_in_pillar=2,
        num_points_spatial=2,
        num_points_temporal=2,
        feedforward_channels=32,
        dropout=0.0)
    cfg.update(kwargs)
    return cfg


def bevdet(channels=(8, 8), neck_channels=None, **kwargs) -> dict:
    """A BEVDet encoder on an 8x8 BEV with a two-stage SECOND + SECONDFPN.

    Args:
        channels (tuple[int, int]): SECOND's stage channels (the neck's
            inputs). Defaults to (8, 8).
        neck_channels (tuple[int, int], optional): SECONDFPN's outputs.
            Defaults to None (``channels``).
        **kwargs: Override keys (``type='BEVDet4DEncoder'``, bins, ...).
    """
    cfg = dict(
        type='BEVDetEncoder',
        in_channels=16,
        context_channels=4,
        depth_bins=(1.0, 41.0, 4.0),
        bev_h=8,
        bev_w=8,
        pc_range=list(PC_RANGE),
        bev_backbone=dict(
            type='SECOND',
            out_channels=list(channels),
            layer_nums=[1, 1],
            layer_strides=[1, 2]),
        bev_neck=dict(
            type='SECONDFPN',
            in_channels=list(channels),
            out_channels=list(neck_channels or channels),
            upsample_strides=[1, 2]))
    cfg.update(kwargs)
    return cfg


def build(cfg: dict, seed: int = 0):
    """``MODELS.build(cfg)`` under ``torch.manual_seed(seed)``, weights
    initialised (as the Runner does)."""
    from mmdet3d.registry import MODELS
    torch.manual_seed(seed)
    model = MODELS.build(cfg)
    model.init_weights()
    return model


def load_tool(name: str):
    """``tools/<name>`` (``.py`` optional) imported as a module, to call
    its ``main()``; each call a fresh module."""
    name = name[:-3] if name.endswith('.py') else name
    spec = importlib.util.spec_from_file_location(
        f'bevscope_tool_{name}', ROOT / 'tools' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def plugin_imports(path: Path):
    """The plugin folders (``utils``, ``studies``, ...) a module of
    :data:`PACKAGE` imports, from its relative and ``projects.bevscope``
    imports."""
    own = path.relative_to(PACKAGE).parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = own[:len(own) - node.level + 1]
            parts = base + tuple((node.module or '').split('.'))
            names = [a.name for a in node.names] if not node.module else []
            for name in names or [None]:
                full = [p for p in parts + (name, ) if p]
                if full:
                    yield full[0]
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            modules = [a.name for a in node.names] if isinstance(
                node, ast.Import) else [node.module]
            for module in modules:
                parts = module.split('.')
                if parts[:2] == ['projects', 'bevscope'] and len(parts) > 2:
                    yield parts[2]


def layer_violations(folder: str, below: set) -> list:
    """How the plugin folder ``folder`` breaks "a top layer": each of its
    modules imports only itself and ``below``, and no module outside it
    imports it.

    Returns:
        list[str]: One line per offending module (empty when it holds).
    """
    found = []
    for path in sorted((PACKAGE / folder).glob('*.py')):
        above = set(plugin_imports(path)) - below - {folder}
        if above:
            found.append(f'{path.name} imports {sorted(above)}')
    for path in sorted(PACKAGE.rglob('*.py')):
        if path.relative_to(PACKAGE).parts[0] == folder:
            continue
        if folder in set(plugin_imports(path)):
            found.append(f'{path.relative_to(PACKAGE)} imports {folder}')
    return found


def depth_head(**kwargs) -> dict:
    """ScopeHead with one transformer layer and a narrow decoder."""
    return dict(
        dict(
            type='ScopeHead',
            patch_size=4,
            grid=(2, 3),
            num_layers=1,
            head_dims=8,
            dec_channels=(4, 8, 8, 16, 16)), **kwargs)


def pose_net() -> dict:
    """The pose net on the tiny ResNet (6 input channels: two frames)."""
    return dict(
        type='SurroundPoseNet',
        encoder=dict(RESNET, in_channels=6, out_indices=(3, )),
        encoder_channels=64,
        dec_channels=16)


def bevscope(cam_names, bev_encoder, neck_channels=16, **kwargs) -> dict:
    """A BEVScope config from the pieces above; ``kwargs`` override keys.

    Args:
        cam_names (list[str]): The cameras.
        bev_encoder (dict, optional): The encoder (None: camera-only, which
            also drops the neck).
        neck_channels (int): FPN output channels (the encoder's input).
    """
    cfg = dict(
        type='BEVScope',
        cam_names=list(cam_names),
        backbone=dict(RESNET, out_indices=(0, 1, 2, 3)),
        img_neck=None if bev_encoder is None else dict(
            type='mmdet.FPN',
            out_channels=neck_channels,
            start_level=3,
            num_outs=1),
        bev_encoder=copy.deepcopy(bev_encoder),
        depth_head=depth_head(),
        pose_net=pose_net(),
        photometric_loss=dict(type='AdaptivePhotometricLoss'),
        smooth_loss=dict(type='SmoothnessLoss', loss_weight=1e-3))
    cfg.update(kwargs)
    return cfg


def synthetic_overrides() -> dict:
    """``model`` overrides that shrink configs/bevscope_bevformer_synthetic
    .py to the tiny sizes (merge with ``cfg.merge_from_dict``)."""
    encoder = bevformer()
    for key in ('type', 'pc_range', 'num_levels'):
        encoder.pop(key)  # the config's own
    return dict(
        backbone=dict(base_channels=8),
        img_neck=dict(out_channels=16),
        bev_encoder=encoder,
        depth_head={
            k: v
            for k, v in depth_head().items() if k != 'type'
        },
        pose_net=dict(
            encoder=dict(base_channels=8),
            encoder_channels=64,
            dec_channels=16))


#: Encoder channels of the ScopeHead unit tests, strides 2..32.
HEAD_CHANNELS = [8, 8, 16, 16, 32]


def scope_head(**kwargs):
    """A seeded ScopeHead on :data:`HEAD_CHANNELS` (6 cameras, a 12x8x12
    BEV of 4x4 patches, a 2x3 token grid); ``kwargs`` override keys."""
    from projects.bevscope.models.scope_head import ScopeHead
    cfg = dict(
        in_channels=HEAD_CHANNELS,
        num_cams=6,
        bev_channels=12,
        bev_shape=(8, 12),
        patch_size=4,
        grid=(2, 3),
        num_layers=2,
        head_dims=8,
        dec_channels=(4, 4, 8, 8, 8))
    cfg.update(kwargs)
    torch.manual_seed(0)
    return ScopeHead(**cfg)


def encoder_feats(b: int,
                  n: int,
                  h: int,
                  w: int,
                  channels,
                  seed: int = 0) -> list:
    """Random encoder features at strides 2, 4, ... of an (h, w) input,
    each (b, n, channels[i], h / 2**(i + 1), w / 2**(i + 1))."""
    gen = torch.Generator().manual_seed(seed)
    return [
        torch.randn(b, n, c, h // 2**(i + 1), w // 2**(i + 1), generator=gen)
        for i, c in enumerate(channels)
    ]


def synthetic_config(name: str, infos: dict, size=(64, 96)):
    """``configs/<name>`` on the tiny world, shrunk for a few cheap steps.

    The backbone, ScopeHead and pose net narrower (the encoder, the losses
    and the data path are the config's own), a ``size`` input and no colour
    jitter; the train and val datasets read the ``synthetic_infos``
    fixture's files.

    Args:
        name (str): A config file name under ``configs/``.
        infos (dict): The ``synthetic_infos`` fixture.
        size (tuple[int, int]): ``(H, W)`` of the input.

    Returns:
        Config: The loaded config (``load_config``).
    """
    from projects.bevscope.utils import load_config
    cfg = load_config(str(CONFIGS / name))
    cfg.merge_from_dict(
        dict(
            model=dict(
                backbone=dict(base_channels=8),
                depth_head=dict(num_layers=1, dec_channels=(4, 8, 8, 16, 16)),
                pose_net=dict(
                    encoder=dict(base_channels=8),
                    encoder_channels=64,
                    dec_channels=16))))
    for split in ('train', 'val'):
        dataset = cfg[f'{split}_dataloader'].dataset
        dataset.update(data_root=infos['data_root'], ann_file=infos[split])
        dataset.pipeline = [
            dict(t, size=size) if t.type == 'SurroundResizeCrop' else t
            for t in dataset.pipeline if t.type != 'SurroundColorJitter'
        ]
    return cfg


def window_ssim(x, y, c1=0.01**2, c2=0.03**2):
    """SSIM from the nine shifted copies of each reflection-padded image.

    Centred statistics (means first, then mean squared deviations), as an
    independent reference; x and y of one shape (M, C, H, W).
    """
    h, w = x.shape[-2:]
    px = F.pad(x, (1, 1, 1, 1), mode='reflect')
    py = F.pad(y, (1, 1, 1, 1), mode='reflect')
    wx = torch.stack(
        [px[..., i:i + h, j:j + w] for i in range(3) for j in range(3)])
    wy = torch.stack(
        [py[..., i:i + h, j:j + w] for i in range(3) for j in range(3)])
    mx, my = wx.mean(0), wy.mean(0)
    vx, vy = ((wx - mx)**2).mean(0), ((wy - my)**2).mean(0)
    cov = ((wx - mx) * (wy - my)).mean(0)
    return ((2 * mx * my + c1) * (2 * cov + c2) / ((mx**2 + my**2 + c1) *
                                                   (vx + vy + c2)))
