"""SurroundDepthVisHook sends the mosaics of fixed val samples."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from mmdet3d.registry import HOOKS, LOG_PROCESSORS
from mmdet3d.structures import Det3DDataSample
from mmengine.structures import PixelData

from projects.bevscope.engine import (LossDigitsLogProcessor,
                                      SurroundDepthVisHook)
from projects.bevscope.utils import load_config
from projects.bevscope.visualization import surround_mosaic

CAMS = ['CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT']
H, W = 16, 24


class Dataset:

    def __init__(self, n):
        self.tokens = [f'tok{i}' for i in range(n)]

    def __len__(self):
        return len(self.tokens)

    def get_data_info(self, i):
        return dict(token=self.tokens[i])


class Visualizer:

    def __init__(self):
        self.images = []

    def add_image(self, name, image, step=0):
        self.images.append((name, image, step))


def runner(n=10, it=7):
    loop = SimpleNamespace(dataloader=SimpleNamespace(dataset=Dataset(n)))
    return SimpleNamespace(val_loop=loop, visualizer=Visualizer(), iter=it)


def batch(tokens, seed=0):
    gen = torch.Generator().manual_seed(seed)
    imgs = [
        torch.randint(0, 256, (len(CAMS), 1, 3, H, W),
                      generator=gen).to(torch.uint8) for _ in tokens
    ]
    samples = []
    for tok in tokens:
        s = Det3DDataSample(metainfo=dict(token=tok, cam_names=CAMS))
        s.pred_depth = PixelData(
            depth=1 + 30 * torch.rand(len(CAMS), H, W, generator=gen))
        samples.append(s)
    return dict(inputs=dict(imgs=imgs)), samples


def run_val(hook, run, n):
    hook.before_val(run)
    for start in range(0, n, 4):
        data, outputs = batch(
            [f'tok{i}' for i in range(start, min(n, start + 4))], seed=start)
        hook.after_val_iter(run, start // 4, data, outputs)
        yield data, outputs


def test_sends_the_mosaics_of_evenly_spaced_samples():
    hook = HOOKS.build(dict(type='SurroundDepthVisHook', num_samples=3))
    run = runner(n=10, it=7)
    batches = list(run_val(hook, run, 10))
    names = [name for name, _, _ in run.visualizer.images]
    assert names == ['depth_tok0', 'depth_tok4', 'depth_tok9']
    assert all(step == 7 for _, _, step in run.visualizer.images)
    # what is sent is the mosaic of that sample's images and prediction
    data, outputs = batches[1]  # tok4 .. tok7
    imgs = data['inputs']['imgs'][0][:, 0].permute(0, 2, 3, 1).numpy()
    expect = surround_mosaic(imgs, outputs[0].pred_depth.depth.numpy(), CAMS,
                             (5.0, 80.0))
    assert np.array_equal(run.visualizer.images[1][1], expect)
    # the next validation shows the same samples again, at its iteration
    run.iter = 20
    list(run_val(hook, run, 10))
    assert [n for n, _, s in run.visualizer.images if s == 20] == names


def test_explicit_tokens_and_unknown_ones():
    hook = HOOKS.build(
        dict(type='SurroundDepthVisHook', sample_tokens=['tok2']))
    run = runner(n=5)
    list(run_val(hook, run, 5))
    assert [n for n, _, _ in run.visualizer.images] == ['depth_tok2']
    hook = HOOKS.build(
        dict(type='SurroundDepthVisHook', sample_tokens=['nope']))
    with pytest.raises(ValueError, match=r"\['nope'\] not in the val"):
        hook.before_val(runner(n=5))


def test_the_synthetic_config_turns_it_on():
    config = Path(__file__).resolve().parents[3] / 'configs' / \
        'bevscope_bevformer_synthetic.py'
    cfg = load_config(str(config))
    hooks = [HOOKS.build(h) for h in cfg.custom_hooks]
    assert any(isinstance(h, SurroundDepthVisHook) for h in hooks)
    assert isinstance(
        LOG_PROCESSORS.build(cfg.log_processor), LossDigitsLogProcessor)
