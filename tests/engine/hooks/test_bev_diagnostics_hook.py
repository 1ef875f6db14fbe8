"""BEVDiagnosticsHook: attention on the BEV tokens and gradients reaching
the BEV encoder, read correctly and logged to scalars.json."""
import json
import math
from types import SimpleNamespace

import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmengine.dataset import pseudo_collate
from mmengine.optim import OptimWrapper
from mmengine.registry import init_default_scope
from mmengine.runner import Runner
from torch import nn

from projects.bevscope.datasets.converters import CAM_NAMES
from projects.bevscope.engine.hooks import (BEVDiagnosticsHook, GradientProbe,
                                            bev_attention_shares, grad_rms)
from projects.bevscope.models.scope_head import FusionLayer
from projects.bevscope.utils import load_config
from projects.bevscope.visualization.curves import read_val_records
import tiny

init_default_scope('mmdet3d')


def test_explicit_attention_is_the_one_forward_applies():
    torch.manual_seed(0)
    layer = FusionLayer(16, 2).double().eval()
    x = torch.randn(3, 7, 16, dtype=torch.float64)
    weights = layer.attention_weights(x)
    assert weights.shape == (3, 2, 7, 7)
    assert torch.allclose(weights.sum(-1), torch.ones(3, 2, 7).double())
    # rebuild the layer's output from the weights
    _, _, v = layer._qkv(x)
    attn = (weights @ v).transpose(1, 2).reshape(3, 7, 16)
    y = x + layer.proj(attn)
    y = y + layer.mlp(layer.norm2(y))
    assert torch.allclose(layer(x), y, atol=1e-12)


def test_grad_rms_per_element():
    a = nn.Parameter(torch.zeros(2))
    b = nn.Parameter(torch.zeros(3))
    c = nn.Parameter(torch.zeros(4))  # no gradient: not counted
    a.grad = torch.tensor([3., 4.])
    b.grad = torch.tensor([0., 0., 5.])
    assert grad_rms([a, b, c]) == pytest.approx(math.sqrt(50 / 5))
    assert grad_rms([c]) is None


class Toy(nn.Module):

    def __init__(self):
        super().__init__()
        self.bev_encoder = nn.Linear(4, 3)
        self.backbone = nn.Linear(3, 1)

    def forward(self, x):
        return self.backbone(self.bev_encoder(x).tanh()).pow(2).mean()


def rms(grads):
    return math.sqrt(
        sum(float(g.pow(2).sum()) for g in grads) / sum(g.numel()
                                                        for g in grads))


@pytest.mark.parametrize('accumulate', [1, 2])
def test_probe_reads_the_gradients_the_update_applies(accumulate):
    torch.manual_seed(0)
    toy = Toy()
    groups = dict(
        bev_encoder=list(toy.bev_encoder.parameters()),
        backbone=list(toy.backbone.parameters()))
    wrapper = OptimWrapper(
        torch.optim.SGD(toy.parameters(), lr=0.1),
        accumulative_counts=accumulate)
    batches = [torch.randn(5, 4) for _ in range(accumulate)]
    expected = {}
    for name, params in groups.items():
        per_batch = [torch.autograd.grad(toy(x), params) for x in batches]
        # mmengine divides each loss by accumulative_counts
        expected[name] = rms([
            sum(g[i] for g in per_batch) / accumulate
            for i in range(len(params))
        ])
    probe = GradientProbe(wrapper.optimizer, groups)
    for k, x in enumerate(batches):
        wrapper.update_params(toy(x))
        if k < accumulate - 1:
            assert probe.readings == {}  # no update yet
    probe.remove()
    # after update_params the gradients are gone: only the probe saw them
    assert all(p.grad is None or not p.grad.any() for p in toy.parameters())
    for name in groups:
        assert probe.readings[name] == pytest.approx(expected[name], rel=1e-5)


def tiny_model(**kwargs):
    torch.manual_seed(0)
    model = MODELS.build(
        tiny.bevscope(
            CAM_NAMES,
            tiny.bevformer(),
            data_preprocessor=dict(type='SurroundDepthDataPreprocessor'),
            **kwargs))
    model.init_weights()
    return model


def tiny_batch(infos):
    dataset = DATASETS.build(
        dict(
            type='SurroundDepthDataset',
            data_root=infos['data_root'],
            ann_file=infos['val'],
            frame_ids=[0],
            history_frame='prev_keyframe',
            pipeline=[
                dict(type='LoadSurroundFrames'),
                dict(type='SurroundResizeCrop', size=(64, 96)),
                dict(type='PackSurroundInputs')
            ],
            test_mode=True))
    return pseudo_collate([dataset[1]])


def test_uniform_attention_gives_the_bev_token_fraction(synthetic_infos):
    model = tiny_model().train()
    data = model.data_preprocessor(tiny_batch(synthetic_infos))
    with torch.no_grad():
        for fusion in model.depth_head.fusions.values():
            for layer in fusion.layers:
                layer.qkv.weight.zero_()  # q = k = 0: uniform attention
    shares = bev_attention_shares(model, data['inputs'], data['data_samples'])
    # per camera 2 x 3 image tokens, the 8 x 8 BEV in 4 x 4 patches
    num_img, num_bev = len(CAM_NAMES) * 2 * 3, 2 * 2
    assert sorted(shares) == [f'attn_share_s{k}_l0' for k in range(5)]
    for value in shares.values():
        assert value == pytest.approx(num_bev / (num_img + num_bev))
    assert all(m.training for m in model.modules())  # flags restored


def test_does_nothing_without_a_bev_encoder():
    """A camera-only run of a BEV config (a study row) keeps the hook."""
    said = []
    runner = SimpleNamespace(
        model=MODELS.build(tiny.bevscope(CAM_NAMES, None)),
        iter=0,
        logger=SimpleNamespace(info=said.append))
    hook = BEVDiagnosticsHook(interval=1)
    hook.before_train(runner)
    assert 'no bev_encoder' in said[0]
    hook.before_train_iter(runner, 0)  # would read model.bev_encoder
    hook.after_train_iter(runner, 0)
    assert hook._probe is None


def test_training_logs_the_readings_to_scalars_json(synthetic_infos, tmp_path):
    cfg = load_config('configs/bevscope_bevformer_synthetic.py')
    cfg.merge_from_dict(dict(model=tiny.synthetic_overrides()))
    dataset = cfg.train_dataloader.dataset
    dataset.update(
        data_root=synthetic_infos['data_root'],
        ann_file=synthetic_infos['train'])
    dataset.pipeline = [
        dict(t, size=(64, 96)) if t.type == 'SurroundResizeCrop' else t
        for t in dataset.pipeline
    ]
    cfg.train_dataloader.update(num_workers=0, persistent_workers=False)
    cfg.work_dir = str(tmp_path)
    cfg.train_cfg = dict(type='IterBasedTrainLoop', max_iters=3)
    cfg.param_scheduler = None
    for key in ('val_dataloader', 'val_cfg', 'val_evaluator',
                'test_dataloader', 'test_cfg', 'test_evaluator'):
        cfg[key] = None
    cfg.default_hooks.checkpoint = None
    cfg.custom_hooks = [dict(type='BEVDiagnosticsHook', interval=2)]
    runner = Runner.from_cfg(cfg)
    runner.train()
    lines = [
        json.loads(line)
        for line in open(next(tmp_path.rglob('scalars.json')))
    ]
    readings = [x for x in lines if 'bev/grad_ratio' in x]
    assert [x['step'] for x in readings] == [2]  # iteration 2 of 3
    got = readings[0]
    # a training-time row: the learning-curve reader finds no validation
    assert got['iter'] == 2
    assert read_val_records(str(tmp_path)) == []
    old = dict(got)
    del old['iter']  # as the hook wrote it before: still not a validation
    path = next(tmp_path.rglob('scalars.json'))
    with open(path, 'a') as f:
        f.write(json.dumps(old) + '\n')
    assert read_val_records(str(tmp_path)) == []
    assert got['bev/grad_rms_bev_encoder'] > 0
    assert got['bev/grad_ratio'] == pytest.approx(
        got['bev/grad_rms_bev_encoder'] / got['bev/grad_rms_backbone'])
    shares = [v for k, v in got.items() if k.startswith('bev/attn_share_')]
    assert len(shares) == 5  # one layer at each of the 5 scales
    assert all(0 < v < 1 for v in shares)
    hub = runner.message_hub.get_scalar('bev/grad_ratio')
    assert hub.current() == pytest.approx(got['bev/grad_ratio'])
