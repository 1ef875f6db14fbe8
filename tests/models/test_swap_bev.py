"""The swapped-BEV control: partners of the dataset, the partner's BEV in
the model, the history cache beside it."""
import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmengine.dataset import pseudo_collate
from mmengine.registry import init_default_scope

import projects.bevscope  # noqa: F401
from projects.bevscope.datasets import bev_swap_partners
from projects.bevscope.datasets.converters import CAM_NAMES
import tiny

init_default_scope('mmdet3d')

SIZE = (64, 96)


def dataset(infos, **kwargs):
    cfg = dict(
        type='SurroundDepthDataset',
        data_root=infos['data_root'],
        ann_file=infos['val'],
        frame_ids=[0],
        history_frame='prev_keyframe',
        pipeline=[
            dict(type='LoadSurroundFrames'),
            dict(type='SurroundResizeCrop', size=SIZE),
            dict(type='PackSurroundInputs')
        ],
        test_mode=True)
    cfg.update(kwargs)
    return DATASETS.build(cfg)


def model(**kwargs):
    torch.manual_seed(0)
    cfg = tiny.bevscope(
        CAM_NAMES,
        tiny.bevformer(),
        data_preprocessor=dict(type='SurroundDepthDataPreprocessor'),
        **kwargs)
    net = MODELS.build(cfg)
    net.init_weights()
    return net.eval()


def head_bev(net, item):
    """The BEV that ScopeHead receives for one dataset item, and the disp."""
    seen = []
    handle = net.depth_head.register_forward_pre_hook(
        lambda module, args: seen.append(args[1]))
    try:
        data = net.data_preprocessor(pseudo_collate([item]))
        with torch.no_grad():
            out = net(data['inputs'], data['data_samples'], mode='tensor')
    finally:
        handle.remove()
    return seen[0], out


@pytest.mark.parametrize('num', [2, 3, 7, 50])
def test_partners_are_one_deterministic_cycle(num):
    partners = bev_swap_partners(num, seed=0)
    assert not (partners == np.arange(num)).any()  # nobody its own
    assert sorted(partners) == list(range(num))  # everybody someone's
    visited, i = set(), 0
    for _ in range(num):
        visited.add(i)
        i = partners[i]
    assert i == 0 and len(visited) == num  # one cycle through all
    assert np.array_equal(partners, bev_swap_partners(num, seed=0))
    if num > 3:
        assert not np.array_equal(partners, bev_swap_partners(num, seed=1))


def test_a_split_of_one_sample_has_no_partner():
    with pytest.raises(ValueError, match='no other sample'):
        bev_swap_partners(1, seed=0)


def test_dataset_appends_the_partner_frames(synthetic_infos):
    own = dataset(synthetic_infos)
    swap = dataset(synthetic_infos, bev_swap_seed=3)
    partners = bev_swap_partners(len(own), seed=3)
    for i, p in enumerate(partners):
        item, other = swap[i], own[p]
        meta, other_meta = item['data_samples'].metainfo, other[
            'data_samples'].metainfo
        assert meta['frame_ids'] == [
            0, 'prev_keyframe', 'swap', 'swap_prev_keyframe'
        ]
        assert meta['token'] == own[i]['data_samples'].metainfo['token']
        assert meta['swap_token'] == other_meta['token'] != meta['token']
        imgs = item['inputs']['imgs']
        assert torch.equal(imgs[:, :2], own[i]['inputs']['imgs'])
        assert torch.equal(imgs[:, 2:], other['inputs']['imgs'])
        for key in ('cam2img', 'cam2ego', 'ego2global'):
            assert np.array_equal(meta[key][:, 2:], other_meta[key])
        # resized with the partner's own numbers, bit for bit
        for key in ('lidar2img', 'lidar2ego', 'lidar_ego2global'):
            assert np.array_equal(meta[f'swap_{key}'], other_meta[key]), key


def test_head_gets_the_partner_bev_and_the_cache_keeps_the_own(
        synthetic_infos):
    own_ds = dataset(synthetic_infos)
    swap_ds = dataset(synthetic_infos, bev_swap_seed=0)
    partners = bev_swap_partners(len(own_ds), seed=0)
    order = sorted(
        range(len(own_ds)), key=lambda i: own_ds.get_data_info(i)['frame_idx'])
    plain, swapped, alone = model(), model(swap_bev=True), model()
    for i in order:  # scene order: the cache is used from the second on
        ref_bev, ref = head_bev(plain, own_ds[i])
        got_bev, got = head_bev(swapped, swap_ds[i])
        alone.eval()  # forget its cache: the partner's history computed
        partner_bev, _ = head_bev(alone, own_ds[partners[i]])
        assert torch.equal(got_bev, partner_bev)
        assert not torch.equal(got_bev, ref_bev)
        # the own BEV is still built (and given to a detection head)
        assert torch.equal(got['bev'], ref['bev'])
        assert plain.history_states.keys() == swapped.history_states.keys()
        for key, entry in plain.history_states.items():
            for name, value in entry.items():
                assert torch.equal(swapped.history_states[key][name],
                                   value), name
    assert len(plain.history_states) == 1


def test_swap_needs_partner_frames_an_encoder_and_test_time(synthetic_infos):
    with pytest.raises(ValueError, match='swap_bev=True replaces the BEV'):
        MODELS.build(
            tiny.bevscope(
                CAM_NAMES, None, swap_bev=True, depth_head=tiny.depth_head()))
    with pytest.raises(ValueError, match='zero_bev=True replaces the BEV'):
        MODELS.build(tiny.bevscope(CAM_NAMES, None, zero_bev=True))
    with pytest.raises(ValueError, match='two controls'):
        model(swap_bev=True, zero_bev=True)
    with pytest.raises(ValueError, match='set bev_swap_seed'):
        head_bev(model(swap_bev=True), dataset(synthetic_infos)[0])
    net = model(swap_bev=True).train()
    data = net.data_preprocessor(
        pseudo_collate([dataset(synthetic_infos, bev_swap_seed=0)[0]]))
    with pytest.raises(ValueError, match='test-time control'):
        net.loss(data['inputs'], data['data_samples'])
