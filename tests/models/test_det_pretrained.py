"""Depth on a detection-trained BEV encoder: the configs load what they say.

``bevscope_bevformer_synthetic_long_det-pretrained.py`` initialises image
backbone, neck and BEV encoder from a checkpoint of the detection recipe
(``bevscope_bevformer_det-only_synthetic_long.py``) and the rest as usual;
the ``det-frozen`` variant gives the BEV encoder no learning rate.
"""
from pathlib import Path

import pytest
import torch
from mmdet3d.registry import MODELS
from mmengine.optim import build_optim_wrapper
from mmengine.registry import init_default_scope

from projects.bevscope.utils import load_config

init_default_scope('mmdet3d')
ROOT = Path(__file__).resolve().parents[2] / 'configs'
LOADED = ('backbone', 'img_neck', 'bev_encoder')


@pytest.fixture(scope='module')
def det_checkpoint(tmp_path_factory):
    """A checkpoint of the detection recipe's model (weights drawn here)."""
    cfg = load_config(
        str(ROOT / 'bevscope_bevformer_det-only_synthetic_long.py'))
    torch.manual_seed(1)
    det = MODELS.build(cfg.model)
    det.init_weights()
    with torch.no_grad():  # weights no initialiser would draw
        for p in det.parameters():
            p.add_(torch.randn_like(p))
    path = tmp_path_factory.mktemp('det') / 'epoch_70.pth'
    torch.save(dict(state_dict=det.state_dict(), meta={}), path)
    return str(path), det.state_dict()


def _depth_model(name, checkpoint):
    cfg = load_config(str(ROOT / name))
    for part in LOADED:
        cfg.model[part].init_cfg.checkpoint = checkpoint
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    model.init_weights()
    return cfg, model


def test_det_pretrained_loads_backbone_neck_and_bev_encoder(det_checkpoint):
    path, det_state = det_checkpoint
    _, model = _depth_model(
        'bevscope_bevformer_synthetic_long_det-pretrained.py', path)
    state = model.state_dict()
    loaded = [k for k in state if k.split('.')[0] in LOADED]
    assert len(loaded) > 100
    for key in loaded:
        assert torch.equal(state[key], det_state[key]), key
    # the depth head and pose net are not in the detector's checkpoint
    # (det-only freezes them at their initial weights): drawn anew
    for key, param in model.named_parameters():
        if key.split('.')[0] in ('depth_head', 'pose_net'):
            assert not torch.equal(param, det_state[key]), key


def test_det_frozen_gives_the_bev_encoder_no_learning_rate(det_checkpoint):
    path, _ = det_checkpoint
    cfg, model = _depth_model(
        'bevscope_bevformer_synthetic_long_det-frozen.py', path)
    wrapper = build_optim_wrapper(model, cfg.optim_wrapper)
    names = {id(p): n for n, p in model.named_parameters()}
    seen = set()
    for group in wrapper.optimizer.param_groups:
        for p in group['params']:
            part = names[id(p)].split('.')[0]
            seen.add(part)
            if part == 'bev_encoder':
                assert group['lr'] == 0.0, names[id(p)]
            else:
                assert group['lr'] > 0, names[id(p)]
    assert {'bev_encoder', 'backbone', 'depth_head', 'pose_net'} <= seen
