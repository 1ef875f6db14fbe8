"""Tests of the BEVScope detector on random tensors and a smoke training.

The random batches have a consistent rig (cameras looking around the car,
ego driving forward), so every geometric path runs; the smoke test trains
the synthetic config on the generated synthetic world.
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import Det3DDataSample
from mmengine.dataset import pseudo_collate
from mmengine.optim import OptimWrapper
from mmengine.registry import init_default_scope
from mmengine.runner import Runner

from projects.bevscope.models.geometry import inverse, pose_vec_to_mat, warp
from projects.bevscope.synthetic import load_dense_depth
from projects.bevscope.utils import load_config
import tiny

init_default_scope('mmdet3d')

YAWS = {  # optical axis yaw in the ego frame (x forward, y left), degrees
    'CAM_FRONT': 0,
    'CAM_FRONT_RIGHT': -55,
    'CAM_FRONT_LEFT': 55,
    'CAM_BACK': 180,
    'CAM_BACK_LEFT': 110,
    'CAM_BACK_RIGHT': -110
}
CAMS = list(YAWS)


def tiny_model_cfg(cam_names, bev=True, **kwargs):
    cfg = tiny.bevscope(
        cam_names,
        tiny.bevformer() if bev else None,
        pose_loss=dict(type='PoseConsistencyLoss', loss_weight=1e-4),
        depth_cons_loss=dict(type='DepthConsistencyLoss', loss_weight=1e-4),
        sources=('temporal', 'spatial'),
        min_depth=0.5,
        max_depth=40.0)
    cfg.update(kwargs)
    return cfg


def rig(cam_names):
    """cam2ego (N, 4, 4): z forward along the yaw, x right, y down."""
    mats = []
    for name in cam_names:
        yaw = math.radians(YAWS[name])
        z = torch.tensor([math.cos(yaw), math.sin(yaw), 0.])
        x = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.])
        y = torch.tensor([0., 0., -1.])
        mat = torch.eye(4)
        mat[:3, :3] = torch.stack([x, y, z], 1)
        mat[:3, 3] = torch.tensor([z[0], z[1], 1.5])
        mats.append(mat)
    return torch.stack(mats)


def make_batch(b=2,
               cam_names=CAMS[:3],
               frame_ids=(0, -1, 1),
               h=64,
               w=64,
               seed=0):
    """Preprocessed inputs and data samples of a consistent rig."""
    gen = torch.Generator().manual_seed(seed)
    n, t = len(cam_names), len(frame_ids)
    raw = torch.rand(b, n, t, 3, h // 8, w // 8, generator=gen)
    raw = F.interpolate(raw.flatten(0, 2), (h, w), mode='bilinear')
    raw = raw.view(b, n, t, 3, h, w)
    mean = torch.tensor([123.675, 116.28, 103.53]).view(3, 1, 1)
    std = torch.tensor([58.395, 57.12, 57.375]).view(3, 1, 1)
    K = torch.eye(4)
    K[0, 0] = K[1, 1] = 0.6 * w
    K[0, 2], K[1, 2] = (w - 1) / 2, (h - 1) / 2
    cam2ego = rig(cam_names)[None, :, None].expand(b, n, t, 4, 4)
    ego2global = torch.stack([
        pose_vec_to_mat(
            torch.tensor([0., 0., 0.02 * f]), torch.tensor([f * 1., 0., 0.]))
        for f in frame_ids
    ])[None, None].expand(b, n, t, 4, 4).clone()
    lidar2ego = torch.eye(4)
    lidar2ego[2, 3] = 1.8
    lidar2ego = lidar2ego.expand(b, 4, 4)
    lidar_ego2global = ego2global[:, 0, 0]
    cam2img = K.expand(b, n, t, 4, 4)
    lidar2img = (
        cam2img[:, :, 0] @ inverse(cam2ego[:, :, 0]) @ inverse(
            ego2global[:, :, 0]) @ (lidar_ego2global @ lidar2ego)[:, None])
    inputs = dict(
        imgs=(raw * 255 - mean) / std,
        imgs_raw=raw,
        cam2img=cam2img.contiguous(),
        cam2ego=cam2ego.contiguous(),
        ego2global=ego2global,
        lidar2img=lidar2img,
        lidar2ego=lidar2ego.contiguous(),
        lidar_ego2global=lidar_ego2global)
    samples = [
        Det3DDataSample(
            metainfo=dict(
                cam_names=list(cam_names),
                frame_ids=list(frame_ids),
                token=f'sample{i}',
                img_shape=(h, w))) for i in range(b)
    ]
    return inputs, samples


def grad_norm(module):
    grads = [
        p.grad.abs().sum() for p in module.parameters() if p.grad is not None
    ]
    return float(sum(grads)) if grads else 0.0


@pytest.mark.parametrize('bev', [True, False])
def test_loss_keys_and_gradients(bev):
    model = tiny.build(tiny_model_cfg(CAMS[:3], bev=bev))
    inputs, samples = make_batch()
    losses = model.loss(inputs, samples)
    assert set(losses) == {
        'loss_photometric', 'loss_spatial', 'loss_smooth', 'loss_pose',
        'loss_depth_cons'
    }
    assert all(torch.isfinite(v) and v.requires_grad for v in losses.values())
    assert losses['loss_photometric'] > 0
    sum(losses.values()).backward()
    parts = ['backbone', 'depth_head', 'pose_net'
             ] + (['bev_encoder'] if bev else [])
    for part in parts:
        assert grad_norm(getattr(model, part)) > 0, part
    if bev:
        assert grad_norm(model.img_neck) > 0
        assert model.depth_head.fusions['4'].bev_embed.weight.grad.abs().sum(
        ) > 0
    else:
        assert model.bev_encoder is None and not model.depth_head.use_bev


def test_joint_pose_and_spatio_temporal_sources():
    cfg = tiny_model_cfg(
        CAMS[:3], sources=('temporal', 'spatial', 'spatio_temporal'))
    cfg['pose_net'] = dict(cfg['pose_net'], pose_mode='joint')
    model = tiny.build(cfg)
    inputs, samples = make_batch(b=1)
    motions = {
        t:
        model.pose_net(inputs['imgs'][:, :, 0], inputs['imgs'][:, :, t], f,
                       inputs['cam2ego'][:, :, 0])['cam_T_cam']
        for t, f in ((1, -1), (2, 1))
    }
    src = model.photo_sources(inputs, [0, -1, 1], motions)
    # 2 temporal + 2 spatial + 2 x 2 spatio-temporal views per camera
    assert src['img'].shape[2] == 8 and src['identity'].shape[2] == 2
    # which camera j and frame t each source is, read off its image (every
    # image of the batch differs): the frame index of a source is its
    # place in ``identity`` (t - 1) for the same camera, -1 for another's
    raw = inputs['imgs_raw'][0]
    kinds = []
    for i in range(3):
        for k in range(2):
            assert torch.equal(src['identity'][0, i, k], raw[i, k + 1])
        views = [[(j, t) for j in range(3) for t in range(3)
                  if torch.equal(img, raw[j, t])] for img in src['img'][0, i]]
        assert all(len(v) == 1 for v in views)
        views = [v[0] for v in views]
        assert src['frames'] == [t - 1 if j == i else -1 for j, t in views]
        kinds.append(
            sorted('temporal' if j == i else 'spatial' if t ==
                   0 else 'spatio_temporal' for j, t in views))
    assert kinds == [['spatial'] * 2 + ['spatio_temporal'] * 4 +
                     ['temporal'] * 2] * 3
    losses = model.loss(inputs, samples)
    assert all(torch.isfinite(v) for v in losses.values())
    # one ego motion for all cameras: nothing for pose consistency to fix
    assert losses['loss_pose'] < 1e-9


def test_predict_gives_metric_depth_per_camera():
    model = tiny.build(tiny_model_cfg(CAMS, init_depth=10.0)).eval()
    inputs, samples = make_batch(b=1, cam_names=CAMS, frame_ids=(0, -1))
    with torch.no_grad():
        out = model.predict(inputs, samples)
    depth = out[0].pred_depth.depth
    assert depth.shape == (6, 64, 64)
    assert (depth >= 0.5).all() and (depth <= 40.0).all()
    assert 5.0 < depth.median() < 20.0  # init_depth
    disp = model(inputs, samples, mode='tensor')['disp']
    assert [tuple(d.shape) for d in disp] == [(1, 6, 1, 64 // 2**s, 64 // 2**s)
                                              for s in range(4)]


def test_batch_elements_are_independent():
    """No state across samples or calls: sample 1 alone == in a batch.

    In float64: a batch of two runs other kernels (blockings, vector
    tails) than a batch of one, whose float32 rounding differs; float64
    rounding through the network stays far below 1e-12.
    """
    model = tiny.build(tiny_model_cfg(CAMS[:3])).eval().double()
    inputs, samples = make_batch(b=2)
    inputs = {k: v.double() for k, v in inputs.items()}
    single = {k: v[1:] for k, v in inputs.items()}
    with torch.no_grad():
        both = model(inputs, samples, mode='tensor')['disp'][0]
        alone = model(single, samples[1:], mode='tensor')['disp'][0]
        again = model(inputs, samples, mode='tensor')['disp'][0]
    assert torch.allclose(both[1:], alone, rtol=0, atol=1e-12)
    assert torch.equal(both, again)


def test_spatial_sources_use_the_extrinsics():
    # far depths, so that neighbouring views overlap
    model = tiny.build(
        tiny_model_cfg(
            CAMS[:3],
            sources=('spatial', ),
            spatial_mode='min',
            photometric_loss=dict(type='PhotometricLoss'),
            min_depth=20.0))
    inputs, samples = make_batch(b=1)
    src = model.photo_sources(inputs, [0, -1, 1], {})
    # 3 cameras in a ring: each has two neighbours -> two spatial sources
    assert src['img'].shape[:3] == (1, 3, 2) and src['identity'] is None
    cam2global = inputs['ego2global'][0, :, 0] @ inputs['cam2ego'][0, :, 0]
    point = torch.tensor([5., 2., 1., 1.])  # a world point
    for i in range(3):
        for s in range(2):
            T = src['T'][0, i, s]
            # the neighbour whose image was picked
            j = [
                k for k in range(3)
                if torch.equal(src['img'][0, i, s], inputs['imgs_raw'][0, k,
                                                                       0])
            ]
            assert len(j) == 1 and j[0] != i
            p_i = inverse(cam2global[i]) @ point
            p_j = inverse(cam2global[j[0]]) @ point
            assert torch.allclose(T @ p_i, p_j, atol=1e-4)
    losses = model.loss(inputs, samples)  # no pose needed, no loss_pose
    assert 'loss_pose' not in losses and losses['loss_photometric'] > 0


def test_bad_batches_give_clear_errors():
    model = tiny.build(tiny_model_cfg(CAMS[:3]))
    inputs, samples = make_batch(cam_names=CAMS[:2])
    with pytest.raises(ValueError, match='2 cameras.*configured for 3'):
        model.loss(inputs, samples)
    inputs, samples = make_batch(cam_names=[CAMS[0], CAMS[2], CAMS[1]])
    with pytest.raises(ValueError, match='has cameras'):
        model.loss(inputs, samples)
    inputs, samples = make_batch(frame_ids=(0, ))
    with pytest.raises(ValueError, match='need an adjacent frame'):
        model.loss(inputs, samples)
    inputs, samples = make_batch(h=48)
    with pytest.raises(ValueError, match='divisible by 32'):
        model.loss(inputs, samples)
    with pytest.raises(ValueError, match='use_bev'):
        tiny.build(
            tiny_model_cfg(
                CAMS[:3],
                bev=False,
                depth_head=dict(
                    tiny_model_cfg(CAMS)['depth_head'], use_bev=True)))


def test_checkpoint_from_another_architecture_is_refused():
    model = tiny.build(tiny_model_cfg(CAMS[:3]))
    same = tiny.build(tiny_model_cfg(CAMS[:3]), seed=1)
    same.load_state_dict(model.state_dict())
    for (k, v), w in zip(same.state_dict().items(),
                         model.state_dict().values()):
        assert torch.equal(v, w), k
    camera_only = tiny.build(tiny_model_cfg(CAMS[:3], bev=False))
    with pytest.raises(
            RuntimeError, match='another architecture.*'
            'bev_encoder'):
        model.load_state_dict(camera_only.state_dict(), strict=False)
    wider = tiny_model_cfg(CAMS[:3])
    wider['depth_head'] = dict(wider['depth_head'], head_dims=4, grid=(3, 3))
    with pytest.raises(RuntimeError, match='shape mismatches'):
        model.load_state_dict(tiny.build(wider).state_dict(), strict=False)


def test_non_finite_loss_skips_the_update(monkeypatch):
    model = tiny.build(tiny_model_cfg(CAMS[:3]))
    optim = torch.optim.Adam(model.parameters(), lr=1e-2)
    inputs, samples = make_batch(b=1)
    # one real step so that Adam has moments that a zero gradient would use
    sum(model.loss(inputs, samples).values()).backward()
    optim.step()
    optim.zero_grad()
    before = copy.deepcopy(dict(model.named_parameters()))
    moments = copy.deepcopy(optim.state_dict())
    monkeypatch.setattr(model.smooth_loss, 'forward',
                        lambda disp, img: disp.sum() * float('nan'))
    warnings = []
    monkeypatch.setattr('projects.bevscope.models.losses.utils.print_log',
                        lambda msg, **kwargs: warnings.append(msg))
    losses = model.loss(inputs, samples)
    assert warnings and 'loss_smooth' in warnings[0]
    assert all(v == 0 for v in losses.values())
    sum(losses.values()).backward()
    optim.step()
    for k, v in model.named_parameters():
        assert torch.equal(v, before[k]), k
    assert str(optim.state_dict()) == str(moments)


# ----------------------------------------------------------------------
# on the generated synthetic world
# ----------------------------------------------------------------------
CONFIG = Path(__file__).resolve().parents[2] / 'configs' / \
    'bevscope_bevformer_synthetic.py'
TINY = tiny.synthetic_overrides()


def synthetic_cfg(infos, size=(64, 96), jitter=None):
    """The synthetic config with tiny sizes on the fixture's data.

    ``jitter``: the colour jitter's probability, None removes it.
    """
    cfg = load_config(str(CONFIG))
    cfg.merge_from_dict(dict(model=TINY))
    for split in ('train', 'val', 'test'):
        dataset = cfg[f'{split}_dataloader'].dataset
        dataset.update(
            data_root=infos['data_root'],
            ann_file=infos['train' if split == 'train' else 'val'])
        dataset.pipeline = [
            dict(t, size=size) if t.type == 'SurroundResizeCrop' else
            dict(t, prob=jitter) if t.type == 'SurroundColorJitter' else t
            for t in dataset.pipeline
            if jitter is not None or t.type != 'SurroundColorJitter'
        ]
    return cfg


def test_true_depth_and_motion_minimise_the_photometric_loss(synthetic_infos):
    """The source assembly and warp agree with the rendered world, with
    every camera's colours jittered (the losses see the raw images)."""
    cfg = synthetic_cfg(synthetic_infos, size=(96, 160), jitter=1.0)
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    model = tiny.build(cfg.model)
    np.random.seed(0)
    batch = model.data_preprocessor(pseudo_collate([dataset[0]]), True)
    inputs = batch['inputs']
    mean = model.data_preprocessor.mean / 255
    std = model.data_preprocessor.std / 255
    jittered = inputs['imgs'] * std + mean
    assert (jittered - inputs['imgs_raw']).abs().mean() > 0.02
    info = dataset.get_data_info(0)
    depth = []
    for cam in cfg.model.cam_names:
        path = Path(info['images'][cam]['img_path'])
        dense = load_dense_depth(
            synthetic_infos['data_root'],
            str(path.relative_to(synthetic_infos['data_root'])))
        dense = torch.from_numpy(dense)[None, None]
        dense = F.interpolate(dense, inputs['imgs'].shape[-2:])[0]
        depth.append(
            torch.where(dense > 0, dense, torch.full_like(dense, 1e3)))
    depth = torch.stack(depth)[None]
    cam2global = inputs['ego2global'] @ inputs['cam2ego']
    truth = {
        t: inverse(cam2global[:, :, t]) @ cam2global[:, :, 0]
        for t in (1, 2)
    }
    plain = MODELS.build(dict(type='PhotometricLoss', automask=False))

    def loss(sources, scale):
        model.sources = (sources, )
        src = model.photo_sources(inputs, [0, -1, 1],
                                  truth if sources == 'temporal' else {})
        b, n, s = src['img'].shape[:3]
        h, w = depth.shape[-2:]
        out = warp(
            src['img'].flatten(0, 2),
            (depth * scale)[:, :, None].expand(-1, -1, s, -1, -1,
                                               -1).flatten(0, 2),
            inputs['cam2img'][:, :, :1].expand(-1, -1, s, -1,
                                               -1).flatten(0, 2),
            src['K'].flatten(0, 2), src['T'].flatten(0, 2))
        return plain(inputs['imgs_raw'][:, :, 0].flatten(0, 1),
                     out['img'].view(b * n, s, 3, h,
                                     w), out['valid'].view(b * n, s, 1, h, w))

    for sources in ('temporal', 'spatial'):
        true = loss(sources, 1.0)
        assert true < 0.7 * min(loss(sources, 0.5), loss(sources, 2.0)), \
            sources


def test_smoke_training_on_synthetic_world(synthetic_infos):
    cfg = synthetic_cfg(synthetic_infos)
    dataset = DATASETS.build(cfg.train_dataloader.dataset)
    model = tiny.build(cfg.model)
    data = pseudo_collate([dataset[0]])
    losses = model.loss(**model.data_preprocessor(data, True))
    sum(losses.values()).backward()
    for part in ('backbone', 'img_neck', 'bev_encoder', 'depth_head',
                 'pose_net'):
        assert grad_norm(getattr(model, part)) > 0, part
    # lr 3e-3 on one sample: the loss falls steadily to 0.71-0.75 of its
    # start in 16 steps (measured with the pose net's translation in
    # metres; at lr 1e-2 the metre-scaled translations jump and the loss
    # only reaches 0.78-0.84, unevenly)
    optim = OptimWrapper(torch.optim.Adam(model.parameters(), lr=3e-3))
    optim.zero_grad()
    logs = [model.train_step(data, optim)['loss'] for _ in range(16)]
    assert all(math.isfinite(v) for v in logs)
    assert min(logs[-2:]) < 0.85 * logs[0], logs


def test_resume_continues_exactly(synthetic_infos, tmp_path):
    """Nothing hides in the model: a resumed run ends where a whole one does.
    """

    def run(work_dir, resume_from=None):
        cfg = synthetic_cfg(synthetic_infos)
        cfg.train_dataloader.update(num_workers=0, persistent_workers=False)
        cfg.work_dir = str(work_dir)
        cfg.train_cfg = dict(type='IterBasedTrainLoop', max_iters=3)
        cfg.param_scheduler = dict(
            type='MultiStepLR', by_epoch=False, milestones=[2])
        for key in ('val_dataloader', 'val_cfg', 'val_evaluator',
                    'test_dataloader', 'test_cfg', 'test_evaluator'):
            cfg[key] = None
        cfg.load_from = resume_from
        cfg.resume = resume_from is not None
        cfg.default_hooks.update(
            checkpoint=dict(type='CheckpointHook', interval=1, by_epoch=False),
            logger=dict(type='LoggerHook', interval=1))
        runner = Runner.from_cfg(cfg)
        runner.train()
        return runner.model.state_dict()

    whole = run(tmp_path / 'whole')
    resumed = run(tmp_path / 'resumed', str(tmp_path / 'whole' / 'iter_2.pth'))
    # it did resume: only the last iteration ran again
    assert sorted(p.name for p in (tmp_path / 'resumed').glob('*.pth')) == [
        'iter_3.pth'
    ]
    for key, value in whole.items():
        assert torch.equal(value, resumed[key]), key


def test_ego_pose_motions_come_from_the_recorded_poses():
    inputs, samples = make_batch(b=1)
    cam2ego = inputs['cam2ego'][0, 1, 0].double().numpy()
    ego = inputs['ego2global'][0, 1].double().numpy()  # frames 0, -1, +1
    point = np.array([1.5, -0.7, 9.0, 1.0])  # camera 1's frame at t
    for t in (1, 2):
        world = ego[0] @ cam2ego @ point
        want = np.linalg.inv(ego[t] @ cam2ego) @ world
        got = model_cls().ego_motion(inputs, t)[0, 1].double().numpy()
        # float32 poses of metres: rounding ~1e-6 m, far below 1e-4
        assert np.allclose(got @ point, want, atol=1e-4)
    model = tiny.build(tiny_model_cfg(CAMS[:3], motion_source='ego_pose'))
    assert not any(p.requires_grad for p in model.pose_net.parameters())
    losses = model.loss(inputs, samples)
    sum(losses.values()).backward()
    assert grad_norm(model.depth_head) > 0
    assert grad_norm(model.pose_net) == 0
    with torch.no_grad():
        disps = model(inputs, samples, mode='tensor')['disp']
        motions = {t: model.ego_motion(inputs, t) for t in (1, 2)}
        again = model.depth_losses(inputs, [0, -1, 1], disps, motions)
    for key in again:  # the same float32 computation, run twice
        assert torch.allclose(again[key], losses[key].detach(), rtol=1e-5)
    with pytest.raises(ValueError, match='motion_source'):
        tiny.build(tiny_model_cfg(CAMS[:3], motion_source='gps'))


def model_cls():
    return MODELS.get('BEVScope')
