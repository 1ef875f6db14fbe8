"""The temporal history of the BEV encoders, the encoder contract in the
model, the test-time history cache and the history frame of the dataset."""
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import Det3DDataSample
from mmengine.fileio import dump, load
from mmengine.registry import init_default_scope

import projects.bevscope  # noqa: F401
from projects.bevscope.models.bev_encoders import lss
from projects.bevscope.models.geometry import inverse, pose_vec_to_mat
import tiny

init_default_scope('mmdet3d')

F64 = dict(dtype=torch.float64)
YAWS = (0., 55.)  # two cameras looking ahead and front-left, degrees
ENCODERS = dict(
    bevformer=tiny.bevformer(dropout=0.1),
    # off the 5 m cell edges: camera 0 sits at x = 1 m looking along +x,
    # so bins at 1 + 4k m put frustum points exactly on x = 10 m, a tie
    # that float rounding settles either way (see edge_margin)
    bevdet4d=tiny.bevdet(type='BEVDet4DEncoder', depth_bins=(1.5, 41.5, 4.0)))
ENCODERS['bevdet'] = dict(ENCODERS['bevdet4d'], type='BEVDetEncoder')


def model_cfg(encoder='bevformer', **kwargs):
    cfg = tiny.bevscope([f'CAM{i}' for i in range(len(YAWS))],
                        ENCODERS[encoder],
                        sources=('temporal', ),
                        spatial_mode=None,
                        min_depth=0.5,
                        max_depth=40.0)
    cfg.update(kwargs)
    return cfg


def cam2ego_rig():
    """(N, 4, 4) float64 camera -> ego of the rig."""
    mats = []
    for yaw in map(math.radians, YAWS):
        z = torch.tensor([math.cos(yaw), math.sin(yaw), 0.], **F64)
        x = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.], **F64)
        mat = torch.eye(4, **F64)
        mat[:3, :3] = torch.stack([x, z.new_tensor([0., 0., -1.]), z], 1)
        mat[:3, 3] = torch.tensor([z[0], z[1], 1.5], **F64)
        mats.append(mat)
    return torch.stack(mats)


def frame_images(step, h=64, w=64):
    """Smooth random images of keyframe ``step`` of the scene, (N, 3, H, W).
    """
    gen = torch.Generator().manual_seed(1000 + step)
    raw = torch.rand(len(YAWS), 3, h // 4, w // 4, generator=gen)
    return F.interpolate(raw, (h, w), mode='bilinear')


def make_sample(step,
                frame_ids=(0, ),
                history='prev_keyframe',
                scene='scene-a',
                history_step=None,
                h=64,
                w=64,
                dtype=torch.float32):
    """One sample of a scene driven at 2 m per keyframe, batch of one.

    The photometric frame f of keyframe ``step`` lies at ``step + f / 6``
    (12 Hz sweeps); the history frame is keyframe ``history_step``
    (default ``step - 1``, the target itself at a scene start), with its
    own images and poses, as the dataset loads it. The geometry is computed
    in float64 and the inputs given in ``dtype`` (the dataset's matrices
    are likewise float64 rounded once).
    """
    if history_step is None:
        history_step = max(step - 1, 0)
    times = [step + f / 6 for f in frame_ids]
    imgs = [frame_images(step, h, w)] + [
        frame_images(100 * step + 10 + t, h, w) for t in range(1, len(times))
    ]
    if history is not None:
        times.append(history_step)
        imgs.append(frame_images(history_step, h, w))
    n, t = len(YAWS), len(times)
    raw = torch.stack(imgs, 1)[None].double()
    mean = torch.tensor([123.675, 116.28, 103.53], **F64).view(3, 1, 1)
    std = torch.tensor([58.395, 57.12, 57.375], **F64).view(3, 1, 1)
    K = torch.eye(4, **F64)
    K[0, 0] = K[1, 1] = 0.6 * w
    K[0, 2], K[1, 2] = (w - 1) / 2, (h - 1) / 2
    cam2ego = cam2ego_rig()[None, :, None].expand(1, n, t, 4, 4)
    ego2global = torch.stack([
        pose_vec_to_mat(
            torch.tensor([0., 0., 0.05 * s], **F64),
            torch.tensor([2. * s, 0., 0.], **F64)) for s in times
    ])[None, None].expand(1, n, t, 4, 4).contiguous()
    lidar2ego = torch.eye(4, **F64)
    lidar2ego[2, 3] = 1.8
    lidar2ego = lidar2ego[None]
    lidar_ego2global = ego2global[:, 0, 0]
    cam2img = K.expand(1, n, t, 4, 4).contiguous()
    lidar2img = cam2img[:, :, 0] @ inverse(cam2ego[:, :, 0]) @ inverse(
        ego2global[:, :, 0]) @ (lidar_ego2global @ lidar2ego)[:, None]
    inputs = dict(
        imgs=(raw * 255 - mean) / std,
        imgs_raw=raw,
        cam2img=cam2img,
        cam2ego=cam2ego.contiguous(),
        ego2global=ego2global,
        lidar2img=lidar2img,
        lidar2ego=lidar2ego,
        lidar_ego2global=lidar_ego2global)
    inputs = {k: v.to(dtype) for k, v in inputs.items()}
    ids = list(frame_ids) + ([history] if history is not None else [])
    sample = Det3DDataSample(
        metainfo=dict(
            cam_names=[f'CAM{i}' for i in range(n)],
            frame_ids=ids,
            token=f'{scene}-{step}',
            scene_token=scene,
            frame_idx=step,
            img_shape=(h, w)))
    return inputs, [sample]


def test_history_frame_feeds_the_bev_only_with_temporal_bev():
    inputs, samples = make_sample(3, frame_ids=(0, -1, 1))
    hist, prev = dict(inputs), dict(inputs)
    hist['imgs'] = inputs['imgs'].clone()
    hist['imgs'][:, :, 3] = torch.randn_like(hist['imgs'][:, :, 3])
    prev['imgs'] = inputs['imgs'].clone()
    prev['imgs'][:, :, 1] = torch.randn_like(prev['imgs'][:, :, 1])
    for temporal_bev in (True, False):
        model = tiny.build(model_cfg(temporal_bev=temporal_bev)).eval()
        with torch.no_grad():
            ref = model(inputs, samples, mode='tensor')['disp'][0]
            out_hist = model(hist, samples, mode='tensor')['disp'][0]
            out_prev = model(prev, samples, mode='tensor')['disp'][0]
        # the photometric frame t-1 never feeds the BEV
        assert torch.equal(ref, out_prev)
        if temporal_bev:
            assert (ref - out_hist).abs().max() > 1e-6
        else:
            assert torch.equal(ref, out_hist)


@pytest.mark.parametrize('encoder', ['bevformer', 'bevdet4d'])
def test_history_is_built_in_eval_mode_without_gradient(encoder, monkeypatch):
    model = tiny.build(model_cfg(encoder)).train()
    inputs, samples = make_sample(3, frame_ids=(0, -1, 1))
    calls, feats = [], []
    forward = type(model.bev_encoder).forward

    def encoder_spy(self, *args, **kwargs):
        calls.append(
            dict(
                encoder=self.training,
                backbone=model.backbone.training,
                grad=torch.is_grad_enabled(),
                history=kwargs.get('history',
                                   args[3] if len(args) > 3 else None)))
        return forward(self, *args, **kwargs)

    extract = model.extract_feat

    def extract_spy(imgs):
        feats.append(imgs)
        return extract(imgs)

    monkeypatch.setattr(type(model.bev_encoder), 'forward', encoder_spy)
    monkeypatch.setattr(model, 'extract_feat', extract_spy)
    bn = model.backbone.bn1
    losses = model.loss(inputs, samples)
    # the target's features, then the history frame's (index 3 of T); the
    # encoder runs on the history first
    assert len(calls) == 2 and len(feats) == 2
    assert torch.equal(feats[0], inputs['imgs'][:, :, 0])
    assert torch.equal(feats[1], inputs['imgs'][:, :, 3])
    assert calls[0] == dict(
        encoder=False, backbone=False, grad=False, history=None)
    assert calls[1]['encoder'] and calls[1]['backbone'] and calls[1]['grad']
    assert calls[1]['history'] is not None
    assert not calls[1]['history'].requires_grad
    # flags restored; the history pass left the BatchNorm statistics alone
    assert all(m.training for m in model.modules())
    stats = bn.running_mean.clone()
    changed = dict(inputs)
    changed['imgs'] = inputs['imgs'].clone()
    changed['imgs'][:, :, 3] += 3.
    twin = tiny.build(model_cfg(encoder)).train()
    twin.loss(changed, samples)
    assert torch.equal(twin.backbone.bn1.running_mean, stats)
    sum(losses.values()).backward()
    assert model.bev_encoder.layers[0].ffn.layers[0][0].weight.grad is not \
        None if encoder == 'bevformer' else \
        model.bev_encoder.view_transform.depth_net.weight.grad is not None


def run_scene(model, steps, scene='scene-a', dtype=torch.float32):
    """Predict the keyframes ``steps`` in order; the disparities."""
    out = []
    with torch.no_grad():
        for step in steps:
            inputs, samples = make_sample(step, scene=scene, dtype=dtype)
            out.append(model(inputs, samples, mode='tensor')['disp'][0])
    return out


def spy_history(model):
    """Record every history computation of ``model`` (an instance
    attribute over the method; ``del model.history_state`` ends it).

    Returns:
        tuple[list, list]: The batch size and the output of each.
    """
    calls, outs = [], []
    compute = model.history_state

    def spy(inputs, index):
        calls.append(inputs['imgs'].shape[0])
        outs.append(compute(inputs, index))
        return outs[-1]

    model.history_state = spy
    return calls, outs


def edge_margin(encoder):
    """Smallest distance in metres of a frustum point of the rig (float64)
    to a BEV cell edge or to the height limits of ``encoder``'s grid.

    The rig moves rigidly with its LiDAR frame, so these are the points of
    every frame. Pooling floors the coordinates: a point on an edge goes to
    either cell, as its last bit of rounding says.
    """
    inputs, _ = make_sample(0, history=None, dtype=torch.float64)
    cfg = ENCODERS[encoder]
    depths = torch.arange(*cfg['depth_bins'], **F64)
    points = lss.frustum_points((2, 2), (64, 64), depths, inputs['lidar2img'])
    x0, y0, z0, x1, y1, z1 = cfg['pc_range']
    margins = [(points[..., 2] - z).abs() for z in (z0, z1)]
    for axis, (lo, hi, cells) in enumerate([(x0, x1, cfg['bev_w']),
                                            (y0, y1, cfg['bev_h'])]):
        edges = torch.linspace(lo, hi, cells + 1, **F64)
        margins.append((points[..., axis, None] - edges).abs().min(-1).values)
    return float(torch.stack(margins).min())


@pytest.fixture(scope='module')
def bevdet4d_scene():
    """Keyframes 0-3 of one scene through a BEVDet4D model with the history
    cache and one without (same weights), in float32 and in float64.

    Per dtype: ``disp`` (cached, recomputed) per keyframe, ``state`` and
    ``lidar2global`` (the cache's entry of keyframe k - 1, the recomputed
    history of keyframe k) per keyframe from 1 on, and the batch sizes of
    the history computations of each model (``calls``).
    """
    runs = {}
    for dtype in (torch.float32, torch.float64):
        cached = tiny.build(model_cfg('bevdet4d')).eval().to(dtype)
        plain = tiny.build(model_cfg('bevdet4d',
                                     history_cache=False)).eval().to(dtype)
        run = dict(disp=[], state=[], lidar2global=[])
        calls_cached, _ = spy_history(cached)
        calls_plain, computed = spy_history(plain)
        run['calls'] = dict(cached=calls_cached, plain=calls_plain)
        with torch.no_grad():
            for step in range(4):
                inputs, samples = make_sample(step, dtype=dtype)
                hit = cached.history_states.get(('scene-a', step - 1))
                disp = [
                    m(inputs, samples, mode='tensor')['disp'][0]
                    for m in (cached, plain)
                ]
                run['disp'].append(disp)
                if step:
                    redo = computed[-1]
                    run['state'].append((hit['state'], redo['state'][0]))
                    run['lidar2global'].append(
                        (hit['lidar2global'], redo['lidar2global'][0]))
            # keyframe 3 with keyframe 1 as its history (not counted)
            del plain.history_state
            inputs, samples = make_sample(3, history_step=1, dtype=dtype)
            run['moved'] = plain(inputs, samples, mode='tensor')['disp'][0]
        runs[dtype] = run
    return runs


def test_history_cache_computes_the_history_once(bevdet4d_scene):
    run = bevdet4d_scene[torch.float32]
    assert run['calls']['plain'] == [1, 1, 1, 1]
    assert run['calls']['cached'] == [1]  # only at the scene start
    # the history matters, well above the float32 tolerance of the next test
    disp = run['disp'][3][1]
    tol = 1e-5 * disp.abs().max() + 1e-7
    assert (run['moved'] - disp).abs().max() > 10 * tol


def test_history_cache_equals_the_recomputed_history_in_float64(
        bevdet4d_scene):
    """BEVDet4D's state is its pooled map: cached == recomputed.

    In exact arithmetic the two are the same: the same images through the
    same layers, pooled with ``lidar2img`` of keyframe k - 1 (the input)
    or with the one the model builds from the history frame's poses (equal
    matrices), in the same LiDAR frame. Float64 rounds the two matrix
    chains ~1e-14 apart (entries up to ~40), which moves no frustum point
    off its cell while every point is ``edge_margin`` >= 1 mm from an edge
    (0.1 m here), so what is left is float64 rounding: 1e-12 is over 500
    ulps at these magnitudes (<= 8), and the state of another keyframe
    differs by ~1e-1.
    """
    assert edge_margin('bevdet4d') > 1e-3  # the premise
    run = bevdet4d_scene[torch.float64]
    for key in ('state', 'lidar2global', 'disp'):
        for k, (a, b) in enumerate(run[key]):
            assert a.dtype == torch.float64
            assert torch.allclose(a, b, rtol=0, atol=1e-12), (key, k)


def test_history_cache_equals_the_recomputed_history_in_float32(
        bevdet4d_scene):
    """The same in float32, with the tolerance the float64 case implies.

    The two ``lidar2img`` chains differ by float32 rounding (~1e-5 in the
    entries); the frustum points move by at most ~1e-5 m (41 m x a few
    roundings of 2^-24), so with every point ``edge_margin`` > 1 mm from a
    cell edge both paths pool every point into the same cell, from the
    same features: the states agree bit for bit up to the rounding of
    kernels that depend on where a tensor lies in memory. rtol 1e-5 is ~80
    float32 ulps (2^-23) for that; one point pooled into the neighbour cell
    (what a point on an edge did here: 4e-2 in the state, 4.5e-5 in the
    disparity of keyframe 3) is far outside it.
    """
    assert edge_margin('bevdet4d') > 1e-3  # the premise, in float64
    run = bevdet4d_scene[torch.float32]
    for key in ('state', 'lidar2global', 'disp'):
        for k, (a, b) in enumerate(run[key]):
            assert a.dtype == torch.float32
            assert torch.allclose(a, b, rtol=1e-5, atol=1e-7), (key, k)


def test_history_cache_falls_back_at_a_gap_a_new_scene_and_train():
    model = tiny.build(model_cfg('bevformer')).eval()
    calls, _ = spy_history(model)
    run_scene(model, [0, 1, 2])
    assert calls == [1]
    run_scene(model, [4])  # frame 3 skipped: recompute
    assert calls == [1, 1]
    run_scene(model, [5], scene='scene-b')  # another scene
    assert calls == [1, 1, 1]
    run_scene(model, [6], scene='scene-b')
    assert calls == [1, 1, 1]
    model.train()
    model.eval()  # any mode change forgets the cache
    run_scene(model, [7], scene='scene-b')
    assert calls == [1, 1, 1, 1]
    # a sweep as history is no keyframe: never cached
    model.train().eval()
    with torch.no_grad():
        for step in (1, 2):
            inputs, samples = make_sample(step, history='prev')
            model(inputs, samples, mode='tensor')
    assert calls == [1, 1, 1, 1, 1, 1]


def test_history_cache_in_a_batch_computes_only_the_misses():
    """In float64: a batch of two runs other kernels than two of one
    (float32 would differ by its rounding, ~1e-7); 1e-12 as in the float64
    cache test above."""
    model = tiny.build(model_cfg('bevdet4d')).eval().double()
    calls, _ = spy_history(model)
    run_scene(model, [0], dtype=torch.float64)
    batch = [make_sample(s, dtype=torch.float64) for s in (1, 4)]
    inputs = {k: torch.cat([b[0][k] for b in batch]) for k in batch[0][0]}
    samples = [b[1][0] for b in batch]
    with torch.no_grad():
        both = model(inputs, samples, mode='tensor')['disp'][0]
    assert calls == [1, 1]  # sample 1 from the cache, sample 4 computed
    alone = tiny.build(model_cfg('bevdet4d',
                                 history_cache=False)).eval().double()
    with torch.no_grad():
        ref = [alone(*b, mode='tensor')['disp'][0] for b in batch]
    assert torch.allclose(both, torch.cat(ref), rtol=0, atol=1e-12)


@pytest.mark.parametrize('encoder', ['bevformer', 'bevdet', 'bevdet4d'])
def test_zero_bev_control_has_the_parameters_and_no_bev_information(encoder):
    model = tiny.build(model_cfg(encoder, zero_bev=True)).eval()
    full = tiny.build(model_cfg(encoder)).eval()
    assert sum(p.numel()
               for p in model.parameters()) == sum(p.numel()
                                                   for p in full.parameters())
    inputs, samples = make_sample(2)
    with torch.no_grad():
        ref = model(inputs, samples, mode='tensor')
        ref_full = full(inputs, samples, mode='tensor')['disp'][0]
        for module in (model.bev_encoder, full.bev_encoder):
            for param in module.parameters():
                param.add_(torch.randn_like(param))
        out = model(inputs, samples, mode='tensor')
        out_full = full(inputs, samples, mode='tensor')['disp'][0]
    assert torch.equal(ref['disp'][0], out['disp'][0])
    assert (ref_full - out_full).abs().max() > 1e-6
    # the BEV itself is still given out (for a detection head)
    assert ref['bev'].shape[-2:] == (8, 8)
    assert not torch.equal(ref['bev'], out['bev'])


@pytest.mark.parametrize('encoder', ['bevformer', 'bevdet', 'bevdet4d'])
def test_every_encoder_trains_and_predicts_in_the_model(encoder):
    model = tiny.build(model_cfg(encoder, sources=('temporal', )))
    inputs, samples = make_sample(2, frame_ids=(0, -1, 1))
    losses = model.loss(inputs, samples)
    assert all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    grads = [p.grad for p in model.bev_encoder.parameters()]
    assert any(g is not None and g.abs().sum() > 0 for g in grads)
    model.eval()
    with torch.no_grad():
        out = model.predict(*make_sample(2))
    assert out[0].pred_depth.depth.shape == (len(YAWS), 64, 64)


def test_misfit_configs_are_build_errors():
    with pytest.raises(ValueError, match=r'\[32\] channels.*in_channels=16'):
        MODELS.build(
            model_cfg(
                img_neck=dict(
                    type='mmdet.FPN',
                    out_channels=32,
                    start_level=3,
                    num_outs=1)))
    with pytest.raises(ValueError, match='2 feature levels.*num_levels=1'):
        MODELS.build(
            model_cfg(
                img_neck=dict(
                    type='mmdet.FPN',
                    out_channels=16,
                    start_level=2,
                    num_outs=2)))
    with pytest.raises(ValueError, match=r'\(8, 8\).*patch_size=3'):
        MODELS.build(
            model_cfg(
                depth_head=dict(model_cfg()['depth_head'], patch_size=3)))
    with pytest.raises(ValueError, match='zero_bev'):
        MODELS.build(model_cfg(bev_encoder=None, img_neck=None, zero_bev=True))
    with pytest.raises(TypeError, match='BaseBEVEncoder'):
        MODELS.build(
            model_cfg(
                bev_encoder=dict(
                    type='mmdet.FPN',
                    in_channels=[16],
                    out_channels=16,
                    num_outs=1)))


def test_batch_with_history_needs_matching_frames():
    model = tiny.build(model_cfg()).eval()
    inputs, samples = make_sample(1)
    samples[0].set_metainfo(dict(frame_ids=[0]))  # T = 2 but one id
    with pytest.raises(ValueError, match='history frame last'):
        model(inputs, samples, mode='tensor')


# ----------------------------------------------------------------------
# the dataset's history frame
# ----------------------------------------------------------------------
def dataset(infos, split='val', **kwargs):
    cfg = dict(
        type='SurroundDepthDataset',
        data_root=infos['data_root'],
        ann_file=infos[split],
        frame_ids=[0],
        pipeline=[
            dict(type='LoadSurroundFrames'),
            dict(type='PackSurroundInputs')
        ])
    cfg.update(kwargs)
    return DATASETS.build(cfg)


def test_dataset_loads_the_previous_keyframe_as_history(synthetic_infos):
    ds = dataset(synthetic_infos, history_frame='prev_keyframe')
    infos = [ds.get_data_info(i) for i in range(len(ds))]
    pairs = [(i, j) for i, a in enumerate(infos) for j, b in enumerate(infos)
             if a['scene_token'] == b['scene_token']
             and a['frame_idx'] == b['frame_idx'] + 1]
    starts = [i for i, a in enumerate(infos) if a['frame_idx'] == 0]
    assert pairs and starts
    for i, j in pairs[:2]:
        cur, prev = ds[i], ds[j]
        assert cur['data_samples'].metainfo['frame_ids'] == [
            0, 'prev_keyframe'
        ]
        imgs = cur['inputs']['imgs']
        assert imgs.shape[1] == 2
        assert torch.equal(imgs[:, 1], prev['inputs']['imgs'][:, 0])
        np.testing.assert_allclose(
            cur['data_samples'].metainfo['ego2global'][:, 1],
            prev['data_samples'].metainfo['ego2global'][:, 0])
        for cam, img in infos[i]['images'].items():
            # a keyframe 0.5 s earlier, not the 83 ms sweep
            gap = img['timestamp'] - img['prev_keyframe']['timestamp']
            assert 0.4 < gap < 0.6, (cam, gap)
            assert 0.0 < img['timestamp'] - img['prev']['timestamp'] < 0.15
    start = ds[starts[0]]
    assert torch.equal(start['inputs']['imgs'][:, 1],
                       start['inputs']['imgs'][:, 0])


def test_dataset_history_options_and_old_info_files(synthetic_infos, tmp_path):
    with pytest.raises(ValueError, match='history_frame must be one of'):
        dataset(synthetic_infos, history_frame='keyframe')
    sweep = dataset(synthetic_infos, history_frame='prev')
    info = sweep.get_data_info(1)
    img = info['images'][sweep.cam_names[0]]
    assert img['prev']['img_path'] != img['prev_keyframe']['img_path']
    assert sweep[1]['data_samples'].metainfo['frame_ids'] == [0, 'prev']
    none = dataset(synthetic_infos)
    assert none[1]['inputs']['imgs'].shape[1] == 1
    old = load(synthetic_infos['val'])
    for entry in old['data_list']:
        for cam_info in entry['images'].values():
            cam_info.pop('prev_keyframe')
    path = tmp_path / 'old_infos.pkl'
    dump(old, str(path))
    with pytest.raises(KeyError, match='prev_keyframe.*regenerate'):
        dataset(
            dict(synthetic_infos, val=str(path)),
            history_frame='prev_keyframe')
