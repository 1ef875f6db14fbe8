"""What the BEVScope losses compare and what they reward (issue 9).

The networks see colour-jittered images, the losses the un-augmented ones;
the spatial term makes a wrong metric scale cost something; depth
consistency does not reward shrinking the scene; focal-normalised depth is
metric depth times fx / focal_scale in the losses and the prediction alike.
The checks on the generated synthetic world use its true depth and poses.
"""
import copy
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import DATASETS, MODELS
from mmengine.dataset import pseudo_collate
from test_bevscope import CAMS, TINY, make_batch, tiny_model_cfg

from projects.bevscope.models.geometry import (depth_to_disp, disp_to_depth,
                                               inverse, warp)
from projects.bevscope.synthetic import load_dense_depth
from projects.bevscope.utils import load_config
from tiny import build

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / 'configs' / 'bevscope_bevformer_synthetic.py')
# the paper's 500 px at a 640 px wide input is 125 px at 160
WORLD = dict(TINY, focal_scale=125.0)


def world_cfg(infos, jitter_prob=None, **model):
    """The synthetic config, tiny networks, on the fixture's world.

    Args:
        infos (dict): The ``synthetic_infos`` fixture.
        jitter_prob (float, optional): Colour jitter probability; None
            removes the jitter. Defaults to None.
        **model: Model options to override.
    """
    cfg = load_config(CONFIG)
    cfg.merge_from_dict(dict(model=dict(WORLD, **model)))
    dataset = cfg.train_dataloader.dataset
    dataset.update(data_root=infos['data_root'], ann_file=infos['train'])
    pipeline = []
    for t in dataset.pipeline:
        if t.type == 'SurroundColorJitter':
            if jitter_prob is None:
                continue
            t = dict(t, prob=jitter_prob)
        pipeline.append(t)
    dataset.pipeline = pipeline
    return cfg


def world_batch(cfg, infos, index=0, seed=0):
    """A preprocessed training sample, its true depth and true motions.

    Returns:
        dict: ``model``, ``inputs``, ``frame_ids``, ``depth`` (1, N, 1, H,
        W) true depth (inf where there is no surface) and ``motions``
        ``{t: T_src_from_tgt (1, N, 4, 4)}`` of the true camera poses.
    """
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    model = build(cfg.model)
    np.random.seed(seed)
    data = pseudo_collate([dataset[index]])
    inputs = model.data_preprocessor(data, True)['inputs']
    info = dataset.get_data_info(index)
    root = infos['data_root']
    depth = []
    for cam in cfg.model.cam_names:
        path = info['images'][cam]['img_path']
        dense = torch.from_numpy(
            load_dense_depth(root, path[len(root):].lstrip('/')))
        dense = F.interpolate(
            dense[None, None], inputs['imgs'].shape[-2:],
            mode='nearest-exact')[0]
        depth.append(dense.masked_fill(dense <= 0, float('inf')))
    cam2global = inputs['ego2global'] @ inputs['cam2ego']
    frame_ids = model.frame_ids(inputs, data['data_samples'])
    motions = {
        t: inverse(cam2global[:, :, t]) @ cam2global[:, :, 0]
        for t in range(1, len(frame_ids))
    }
    return dict(
        model=model,
        inputs=inputs,
        frame_ids=frame_ids,
        depth=torch.stack(depth)[None],
        motions=motions)


def as_disp(model, depth, cam2img):
    """The sigmoid disparity of metric ``depth`` (clamped to the range)."""
    if model.focal_scale is not None:
        focal = cam2img[..., 0, 0] / model.focal_scale  # fx / focal_scale
        depth = depth / focal[..., None, None, None]
    depth = depth.clamp(model.min_depth, model.max_depth)
    return depth_to_disp(depth, model.min_depth, model.max_depth)


def scaled_world_losses(world, k, spatial_mode):
    """Photometric terms with every depth and translation times k."""
    model, inputs = world['model'], world['inputs']
    model.spatial_mode = spatial_mode
    motions = {}
    for t, m in world['motions'].items():
        motions[t] = m.clone()
        motions[t][..., :3, 3] *= k
    src = model.photo_sources(inputs, world['frame_ids'], motions)
    disp = as_disp(model, k * world['depth'], inputs['cam2img'][:, :, 0])
    with torch.no_grad():
        return model.photometric(inputs, [disp], src)


# ----------------------------------------------------------------------
# 1. colour jitter stays away from the losses
# ----------------------------------------------------------------------
def test_losses_see_the_unjittered_images(synthetic_infos):
    clean = world_batch(world_cfg(synthetic_infos), synthetic_infos)
    jittered = world_batch(
        world_cfg(synthetic_infos, jitter_prob=1.0), synthetic_infos)
    raw = jittered['inputs']['imgs_raw']
    assert torch.equal(raw, clean['inputs']['imgs_raw'])
    # the networks do see the jitter
    diff = (jittered['inputs']['imgs'] - clean['inputs']['imgs']).abs()
    assert diff.mean() > 0.05


def test_preprocessor_takes_the_raw_images_when_given():
    pre = MODELS.build(dict(type='SurroundDepthDataPreprocessor'))
    inputs, samples = make_batch(b=2)
    for i, sample in enumerate(samples):
        sample.set_metainfo({
            k: inputs[k][i].numpy()
            for k in ('cam2img', 'cam2ego', 'ego2global', 'lidar2img',
                      'lidar2ego', 'lidar_ego2global')
        })
    jittered = (inputs['imgs_raw'] * 200).round()
    raw = (inputs['imgs_raw'] * 255).round()
    batch = dict(imgs=list(jittered), imgs_raw=list(raw))
    out = pre(dict(inputs=batch, data_samples=samples))['inputs']
    assert torch.allclose(out['imgs_raw'], raw / 255)
    assert torch.allclose(
        out['imgs'] * pre.std + pre.mean, jittered, atol=1e-3)
    out = pre(dict(inputs=dict(imgs=list(jittered)),
                   data_samples=samples))['inputs']
    assert torch.allclose(out['imgs_raw'], jittered / 255)
    with pytest.raises(ValueError, match='imgs_raw'):
        pre(
            dict(
                inputs=dict(imgs=list(jittered), imgs_raw=list(raw[:, :1])),
                data_samples=samples))


def test_unjittered_copy_only_where_jitter_is_on(synthetic_infos):
    for prob, kept in ((None, False), (0.0, False), (0.5, True)):
        cfg = world_cfg(synthetic_infos, jitter_prob=prob)
        sample = DATASETS.build(cfg.train_dataloader.dataset)[0]
        assert ('imgs_raw' in sample['inputs']) == kept, prob


def test_true_depth_wins_the_spatial_comparison_with_jitter(synthetic_infos):
    """With jitter on every camera, true depth still beats 0.8x and 1.25x
    in the spatial term (jittered targets would not)."""
    world = world_batch(
        world_cfg(synthetic_infos, jitter_prob=1.0), synthetic_infos)
    spatial = {
        k: scaled_world_losses(world, k, 'separate')['loss_spatial']
        for k in (0.8, 1.0, 1.25)
    }
    assert spatial[1.0] < 0.9 * min(spatial[0.8], spatial[1.25]), spatial


# ----------------------------------------------------------------------
# 2. a wrong metric scale costs something
# ----------------------------------------------------------------------
def test_wrong_scale_raises_the_loss_in_separate_mode(synthetic_infos):
    """True depth and motion times k: the temporal terms cannot tell k, the
    spatial ones can. In one minimum ('min') they barely show it."""
    world = world_batch(world_cfg(synthetic_infos), synthetic_infos)
    rise = {}
    for mode in ('separate', 'min'):
        totals = {
            k: sum(scaled_world_losses(world, k, mode).values())
            for k in (0.5, 1.0, 2.0)
        }
        rise[mode] = min(totals[0.5], totals[2.0]) / totals[1.0] - 1
    assert rise['separate'] > 0.1, rise
    assert rise['separate'] > 3 * rise['min'], rise


def test_separate_spatial_term_is_its_own_minimum():
    model = build(tiny_model_cfg(CAMS[:3], init_depth=10.0))
    inputs, samples = make_batch(b=1)
    losses = model.loss(inputs, samples)
    assert {'loss_photometric', 'loss_spatial'} <= set(losses)
    model.spatial_mode = 'min'  # the same batch in one minimum
    assert 'loss_spatial' not in model.loss(inputs, samples)
    model.spatial_mode = 'separate'
    # the spatial term, computed from the sources independently
    disp = model(inputs, samples, mode='tensor')['disp']
    cam2global = inputs['ego2global'] @ inputs['cam2ego']
    motions = {
        t: inverse(cam2global[:, :, t]) @ cam2global[:, :, 0]
        for t in (1, 2)
    }
    src = model.photo_sources(inputs, [0, -1, 1], motions)
    assert src['frames'] == [0, 1, -1, -1]
    terms = model.photometric(inputs, disp, src)
    h, w = inputs['imgs'].shape[-2:]
    K = inputs['cam2img'][0, :, 0]
    warped, valid = [], []
    for d in disp:
        d = F.interpolate(d[0], (h, w), mode='bilinear')
        depth = disp_to_depth(d, model.min_depth, model.max_depth).depth
        out = [
            warp(src['img'][0, :, s], depth, K, src['K'][0, :, s],
                 src['T'][0, :, s]) for s in (2, 3)
        ]
        warped.append(torch.stack([o['img'] for o in out], 1))
        valid.append(torch.stack([o['valid'] for o in out], 1))
    plain = MODELS.build(dict(type='PhotometricLoss', automask=False))
    expected = 0.06 * plain(inputs['imgs_raw'][0, :, 0], warped, valid)
    # the same warps and photometric error in another batch layout: float32
    # rounding of a mean of ~1e4 terms in [0, 1], ~1e-6 relative: 1e-5
    assert torch.allclose(terms['loss_spatial'], expected, rtol=1e-5)


# ----------------------------------------------------------------------
# 4. depth consistency does not reward shrinking the scene
# ----------------------------------------------------------------------
def test_depth_consistency_at_true_depth_on_the_world(synthetic_infos):
    world = world_batch(world_cfg(synthetic_infos), synthetic_infos)
    inputs, model = world['inputs'], world['model']
    loss = MODELS.build(dict(type='DepthConsistencyLoss', loss_weight=1.0))
    cap = model.max_depth

    def value(k):
        depth = (k * world['depth']).clamp(max=cap)  # the sky at the cap
        return loss(
            depth,
            inputs['cam2img'][:, :, 0],
            inputs['cam2ego'][:, :, 0],
            ego2global=inputs['ego2global'][:, :, 0],
            max_depth=cap,
            return_map=True)

    truth, maps = value(1.0)
    assert maps['valid'].float().mean() > 0.02  # the overlap is counted
    assert truth < 0.01
    for k in (0.5, 0.1):
        assert value(k)[0] >= truth, k


# ----------------------------------------------------------------------
# 5. focal-normalised depth
# ----------------------------------------------------------------------
def two_focal_batch():
    inputs, samples = make_batch(b=1)
    inputs['cam2img'] = inputs['cam2img'].clone()
    inputs['cam2img'][:, 1, :, 0, 0] *= 1.5  # camera 1: 1.5 x the focal
    inputs['cam2img'][:, 1, :, 1, 1] *= 1.5
    return inputs, samples


def test_focal_normalised_depth_in_prediction(monkeypatch):
    """The same network output means fx / focal_scale times the depth."""
    model = build(tiny_model_cfg(CAMS[:3], focal_scale=40.0)).eval()
    inputs, samples = two_focal_batch()
    disp = torch.full((1, 3, 1, 64, 64), 0.3)
    monkeypatch.setattr(model, 'forward_depth',
                        lambda *args: dict(disp=[disp]))
    depth = model.predict(inputs, samples)[0].pred_depth.depth
    plain = disp_to_depth(disp, model.min_depth, model.max_depth).depth
    fx = inputs['cam2img'][0, :, 0, 0, 0]
    assert torch.allclose(depth, plain[0, :, 0] * (fx / 40.0)[:, None, None])
    assert torch.allclose(depth[1] / depth[0], torch.tensor(1.5))


def test_focal_normalised_depth_in_the_losses():
    """Focal on with the normalised truth == focal off with the metric one.

    The same metric scene seen by cameras of different focal lengths needs
    different normalised outputs (metric * focal_scale / fx) and gives the
    same photometric and consistency losses.
    """
    inputs, samples = two_focal_batch()
    metric = 12.0 + 3 * torch.rand(
        1, 3, 1, 64, 64, generator=torch.Generator().manual_seed(0))
    cam2img = inputs['cam2img'][:, :, 0]
    values = {}
    for focal in (None, 40.0):
        model = build(tiny_model_cfg(CAMS[:3], focal_scale=focal))
        disp = as_disp(model, metric, cam2img)
        motions = {
            t:
            inverse(inputs['ego2global'][:, :, t] @ inputs['cam2ego'][:, :, t])
            @ inputs['ego2global'][:, :, 0] @ inputs['cam2ego'][:, :, 0]
            for t in (1, 2)
        }
        src = model.photo_sources(inputs, [0, -1, 1], motions)
        values[focal] = model.photometric(inputs, [disp], src)
        if focal is not None:
            normalised = disp_to_depth(disp, model.min_depth,
                                       model.max_depth).depth
            ratio = normalised[0, 1].mean() / normalised[0, 0].mean()
            assert abs(ratio * 1.5 - 1) < 0.1  # camera 1 predicts 1/1.5
    for key in values[None]:
        assert torch.allclose(
            # the same metric depth reached through another product
            # (normalised x fx / focal_scale): float32 rounding of the
            # depths (~1e-7) moves the bilinear warps and the losses by
            # ~1e-6 relative; 1e-4 with room (1.5x the focal is 50 %)
            values[None][key],
            values[40.0][key],
            rtol=1e-4), key


def test_focal_normalised_depth_reaches_the_depth_consistency_cap(monkeypatch):
    """The cap of depth consistency is each camera's metric cap.

    Disparity 0 everywhere is normalised depth ``max_depth``: the sky in
    every camera, at metric depths ``max_depth * fx / focal_scale`` (0.48
    and 0.72 of it here), all at their camera's cap and left out. A cap of
    ``max_depth`` without the focal factor would count them.
    """
    model = build(tiny_model_cfg(CAMS[:3], focal_scale=80.0))
    inputs, samples = two_focal_batch()
    cam2img = inputs['cam2img'][:, :, 0]
    assert (cam2img[0, :, 0, 0] / 80.0 < 0.9).all()
    disp = torch.zeros(1, 3, 1, 64, 64)
    monkeypatch.setattr(model, 'forward_depth',
                        lambda *args: dict(disp=[disp], bev=None))
    assert model.loss(inputs, samples)['loss_depth_cons'] == 0
    # the same metric depths, uncapped: the cameras overlap and disagree
    metric = model.to_depth(disp, cam2img)
    top = metric.amax((2, 3, 4))[0]
    assert top.tolist() == pytest.approx([19.2, 28.8, 19.2])
    uncapped = model.depth_cons_loss(
        metric,
        cam2img,
        inputs['cam2ego'][:, :, 0],
        ego2global=inputs['ego2global'][:, :, 0])
    assert uncapped > 1e-6


# ----------------------------------------------------------------------
# bad options
# ----------------------------------------------------------------------
@pytest.mark.parametrize('options, match', [
    (dict(sources=('temporal', )), 'needs a spatial'),
    (dict(spatial_mode=None), 'set spatial_mode'),
    (dict(spatial_mode='mean'), 'spatial_mode must be'),
    (dict(spatial_weight=0.0), 'spatial_weight'),
    (dict(focal_scale=0.0), 'focal_scale'),
    (dict(focal_scale=-500.0), 'focal_scale'),
    (dict(sources=('spatial', )), 'adjacent frames'),
])
def test_unusable_signal_options_fail_at_build(options, match):
    with pytest.raises(ValueError, match=match):
        MODELS.build(tiny_model_cfg(CAMS[:3], **options))


def test_temporal_only_and_min_mode_build():
    build(tiny_model_cfg(CAMS[:3], sources=('temporal', ), spatial_mode=None))
    cfg = tiny_model_cfg(
        CAMS[:3],
        sources=('spatial', ),
        spatial_mode='min',
        photometric_loss=dict(type='PhotometricLoss'))
    assert build(cfg).spatial_loss is None


def test_paper_config_has_the_new_defaults():
    model = load_config(str(ROOT / 'configs' / 'bevscope_bevformer.py')).model
    assert model.spatial_mode == 'separate' and model.spatial_weight == 0.06
    assert model.focal_scale == 500.0
    assert copy.deepcopy(model).sources == ('temporal', 'spatial')
