"""Tests of the LSS view transform, BEVDetEncoder and BEVDet4DEncoder."""
import math
from pathlib import Path

import pytest
import torch
from mmdet3d.registry import MODELS
from mmengine.config import Config

import projects.bevscope  # noqa: F401
from projects.bevscope.models.bev_encoders import (BaseBEVEncoder,
                                                   BEVDet4DEncoder,
                                                   BEVDetEncoder)
from projects.bevscope.models.bev_encoders.lss import (frustum_points,
                                                       voxel_pool)
import tiny

ROOT = Path(__file__).resolve().parents[3]
PC_RANGE = (-20., -20., -2., 20., 20., 2.)  # 1 m cells on a 40 x 40 grid
BINS = (1.5, 40.0, 1.0)  # depths 1.5, 2.5, ..., 39.5: mid-cell along x
IMG_SHAPE = (32, 48)
STRIDE = 8  # feature map 4 x 6


def forward_camera(focal=20., img_shape=IMG_SHAPE, j=2, i=1):
    """A camera at the LiDAR origin looking along +x, (1, 1, 4, 4).

    The optical axis passes through the centre of feature pixel (i, j).
    """
    cx, cy = (j + 0.5) * STRIDE - 0.5, (i + 0.5) * STRIDE - 0.5
    lidar2cam = torch.tensor([[0., -1., 0., 0.], [0., 0., -1., 0.],
                              [1., 0., 0., 0.], [0., 0., 0., 1.]])
    cam2img = torch.eye(4)
    cam2img[0, 0] = cam2img[1, 1] = focal
    cam2img[0, 2], cam2img[1, 2] = cx, cy
    return (cam2img @ lidar2cam)[None, None]


def small_encoder(cls=BEVDetEncoder, **kwargs):
    num_bins = len(torch.arange(*BINS))
    cfg = tiny.bevdet(
        channels=(4, 8),
        neck_channels=(4, 4),
        in_channels=1 + num_bins,
        context_channels=2,
        depth_bins=BINS,
        bev_h=40,
        bev_w=40,
        pc_range=PC_RANGE)
    cfg.pop('type')
    cfg.update(kwargs)
    encoder = cls(**cfg)
    encoder.init_weights()
    return encoder.eval()


def point_feature(encoder, depth_bin, value=1.0, i=1, j=2):
    """A (1, 1, C, 4, 6) feature: only pixel (i, j) has context, its depth
    distribution peaked at ``depth_bin``; the depth net is set to read it.
    """
    vt = encoder.view_transform
    num_bins = vt.num_bins
    with torch.no_grad():
        vt.depth_net.weight.zero_()
        vt.depth_net.bias.zero_()
        for b in range(num_bins):  # depth logit b <- channel 1 + b
            vt.depth_net.weight[b, 1 + b] = 1.
        vt.depth_net.weight[num_bins, 0] = 1.  # context 0 <- channel 0
    feat = torch.zeros(1, 1, 1 + num_bins, 4, 6)
    feat[0, 0, 1 + depth_bin] = 50.  # every pixel: that depth
    feat[0, 0, 0, i, j] = value
    return feat


def test_voxel_pool_puts_points_into_their_cells():
    points = torch.tensor([[[0.5, -19.5, 0.], [19.9, 19.9, 1.9],
                            [0.7, -19.2, -1.], [25., 0., 0.], [0., 0., 2.5],
                            [-3.2, 7.6, 0.]]])
    feats = torch.tensor([[[1.], [2.], [3.], [100.], [100.], [4.]]])
    bev = voxel_pool(points, feats, (40, 40), PC_RANGE)
    assert bev.shape == (1, 1, 40, 40)
    # row = floor(y + 20), column = floor(x + 20)
    assert bev[0, 0, 0, 20] == 4.  # two points summed
    assert bev[0, 0, 39, 39] == 2.
    assert bev[0, 0, 27, 16] == 4.
    assert bev.sum() == 10.  # outside x and above z1: dropped


def test_frustum_points_follow_the_camera_ray():
    lidar2img = forward_camera()
    depths = torch.tensor([2., 10.])
    points = frustum_points((4, 6), IMG_SHAPE, depths, lidar2img)
    assert points.shape == (1, 1, 2, 4, 6, 3)
    # feature pixel (1, 2) is on the optical axis: (d, 0, 0)
    assert torch.allclose(
        points[0, 0, :, 1, 2],
        torch.tensor([[2., 0., 0.], [10., 0., 0.]]),
        atol=1e-5)
    # one feature pixel to the right: 8 pixels, y = -8 / f * d
    assert torch.allclose(
        points[0, 0, 1, 1, 3], torch.tensor([10., -4., 0.]), atol=1e-5)


@pytest.mark.parametrize('depth_bin', [3, 12])
@torch.no_grad()
def test_lss_pools_a_feature_at_its_ego_position(depth_bin):
    encoder = small_encoder()
    feat = point_feature(encoder, depth_bin, value=2.)
    out = encoder.view_transform(feat, forward_camera(), IMG_SHAPE)
    bev = out['bev'][0, 0]
    depth = BINS[0] + depth_bin * BINS[2]  # x of the point, y = 0
    row, col = 20, int(math.floor(depth + 20))
    assert bev[row, col] == pytest.approx(2., rel=1e-3)
    assert bev.abs().sum() == pytest.approx(2., rel=1e-3)
    assert out['depth'].shape == (1, 1, encoder.view_transform.num_bins, 4, 6)


@torch.no_grad()
def test_resize_is_handled_by_the_intrinsics():
    """The same ray at twice the input size pools into the same cell."""
    encoder = small_encoder()
    feat = point_feature(encoder, 7)
    small = encoder.view_transform(feat, forward_camera(), IMG_SHAPE)['bev']
    lift = torch.diag(torch.tensor([2., 2., 1., 1.]))
    lift[0, 2] = lift[1, 2] = 0.5  # pixel centres (cv2.resize, x2)
    big = encoder.view_transform(feat, lift @ forward_camera(),
                                 (64, 96))['bev']
    # the same features summed into the same cells (the frustum points lie
    # mid-cell, BINS), so only a point in another cell (a feature of ~1)
    # would show; float32 sums of ~1: 1e-5
    assert torch.allclose(small, big, atol=1e-5)


def test_bevdet_contract_and_gradients():
    encoder = small_encoder().train()
    assert isinstance(encoder, BaseBEVEncoder)
    assert not encoder.uses_history and encoder.state_channels is None
    assert encoder.out_channels == 8 and encoder.bev_shape == (40, 40)
    assert encoder.cell_size == (1.0, 1.0)
    feat = torch.randn(2, 3, encoder.in_channels, 4, 6, requires_grad=True)
    lidar2img = forward_camera().expand(2, 3, 4, 4)
    out = encoder([feat], lidar2img, IMG_SHAPE)
    assert out['bev'].shape == (2, 8, 40, 40) and out['state'] is None
    out['bev'].square().sum().backward()
    assert feat.grad.abs().sum() > 0
    for name, param in encoder.named_parameters():
        assert param.grad is not None and param.grad.abs().sum() > 0, name
    with pytest.raises(ValueError, match='keeps no history'):
        encoder([feat], lidar2img, IMG_SHAPE, torch.zeros(2, 2, 40, 40),
                torch.eye(4).expand(2, 4, 4))


def test_misfit_bev_encoder_is_a_build_error():
    second = dict(type='SECOND', out_channels=[4, 8], layer_nums=[1, 1])
    # the two levels come back at different sizes: cannot be concatenated
    with pytest.raises(ValueError, match=r'cannot run on a 2 x \(30, 30\)'):
        small_encoder(
            bev_h=30,
            bev_w=30,
            bev_backbone=dict(second, layer_strides=[2, 4]))
    # consistent, but at half the BEV size
    with pytest.raises(ValueError, match=r'\(40, 40\) BEV into \(20, 20\)'):
        small_encoder(bev_backbone=dict(second, layer_strides=[2, 2]))
    with pytest.raises(ValueError, match='in_channels=5.*2 channels'):
        small_encoder(
            bev_backbone=dict(
                type='SECOND',
                in_channels=5,
                out_channels=[4, 8],
                layer_nums=[1, 1],
                layer_strides=[1, 2]))
    with pytest.raises(ValueError, match='depth_bins'):
        small_encoder(depth_bins=(5., 1., 1.))


@torch.no_grad()
def test_bevdet4d_aligns_a_static_feature_to_the_same_ego_cell():
    """The history's pooled map, moved by the ego motion, lands where the
    current frame sees the same static point."""
    encoder = small_encoder(BEVDet4DEncoder)
    assert encoder.uses_history and encoder.state_channels == 2
    seen = {}

    def spy(bev):
        seen['input'] = bev
        return torch.zeros(1, 8, 40, 40)

    encoder.encode = spy
    lidar2img = forward_camera()
    # the ego drove 2 m forward: the point 10.5 m ahead was 12.5 m ahead
    prev = encoder([point_feature(encoder, 11)], lidar2img, IMG_SHAPE)
    curr2prev = torch.eye(4)[None].clone()
    curr2prev[0, 0, 3] = 2.
    out = encoder([point_feature(encoder, 9)], lidar2img, IMG_SHAPE,
                  prev['state'], curr2prev)
    current, aligned = seen['input'][0, :2], seen['input'][0, 2:]
    assert out['state'].shape == (1, 2, 40, 40)
    assert current[0, 20, 30] == pytest.approx(1., rel=1e-3)
    assert prev['state'][0, 0, 20, 32] == pytest.approx(1., rel=1e-3)
    assert aligned[0, 20, 30] == pytest.approx(1., rel=1e-3)
    # a shift of exactly 2 cells reads the history at its cell centres, up
    # to float32 grid rounding (a blend of ~1e-7 of the neighbours of a
    # value ~1): 1e-4 with room; unaligned it is off by 1 (below)
    assert torch.allclose(aligned, current, atol=1e-4)
    # without the alignment the history would sit 2 cells further ahead
    assert not torch.allclose(prev['state'][0], current, atol=1e-2)
    # no history: the current map stands in for it
    encoder([point_feature(encoder, 9)], lidar2img, IMG_SHAPE)
    assert torch.equal(seen['input'][0, :2], seen['input'][0, 2:])


def test_bevdet4d_rejects_a_history_of_the_wrong_shape():
    encoder = small_encoder(BEVDet4DEncoder)
    feat = point_feature(encoder, 3)
    with pytest.raises(ValueError, match=r'history has shape'):
        encoder([feat], forward_camera(), IMG_SHAPE, torch.zeros(1, 8, 40, 40),
                torch.eye(4)[None])
    with pytest.raises(ValueError, match='curr2prev'):
        encoder([feat], forward_camera(), IMG_SHAPE, torch.zeros(1, 2, 40, 40))


@pytest.mark.parametrize('name', ['bevdet.py', 'bevdet4d.py'])
def test_paper_configs_build(name):
    cfg = Config.fromfile(
        str(ROOT / 'configs' / '_base_' / 'bev_encoders' / name))
    encoder = MODELS.build(cfg.bev_model.bev_encoder)
    assert encoder.bev_shape == (128, 128) and encoder.cell_size == (0.8, 0.8)
    assert encoder.view_transform.num_bins == 59
    assert encoder.out_channels == 256
    assert encoder.uses_history == (name == 'bevdet4d.py')
