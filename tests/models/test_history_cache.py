"""Tests of the test-time history cache on its own (the model's use of it:
tests/models/test_history.py)."""
import torch
from mmdet3d.structures import Det3DDataSample

from projects.bevscope.models.frame_layout import history_name
from projects.bevscope.models.history_cache import HistoryCache

F64 = dict(dtype=torch.float64)


def translation(x):
    """(4, 4) float64 shift by ``x`` metres along +x."""
    mat = torch.eye(4, **F64)
    mat[0, 3] = x
    return mat


def samples(*keys, frame_ids=(0, -1, 'prev_keyframe')):
    return [
        Det3DDataSample(
            metainfo=dict(
                frame_ids=list(frame_ids), scene_token=s, frame_idx=i))
        for s, i in keys
    ]


def batch(xs):
    """Inputs of len(xs) samples whose LiDAR sits at x = xs[b]."""
    b = len(xs)
    return dict(
        imgs=torch.arange(b, **F64).view(b, 1, 1, 1, 1, 1),
        lidar2ego=torch.eye(4, **F64).expand(b, 4, 4),
        lidar_ego2global=torch.stack([translation(x) for x in xs]))


def test_keys_only_for_a_previous_keyframe_history_with_both_keys():
    assert HistoryCache.keys_of(samples(('a', 3), ('b', 0))) == [('a', 3),
                                                                 ('b', 0)]
    assert HistoryCache.keys_of(samples(('a', 3),
                                        frame_ids=(0, -1, 'prev'))) is None
    assert HistoryCache.keys_of(samples(('a', 3), frame_ids=(0, -1))) is None
    assert HistoryCache.keys_of(None) is None
    no_scene = [
        Det3DDataSample(
            metainfo=dict(frame_ids=[0, 'prev_keyframe'], frame_idx=1))
    ]
    assert HistoryCache.keys_of(no_scene) is None
    # a partner's frames after the history do not hide it
    assert history_name(
        samples(('a', 1),
                frame_ids=(0, 'prev_keyframe', 'swap',
                           'swap_prev_keyframe'))) == 'prev_keyframe'


def test_gather_reuses_the_predecessor_and_computes_only_the_misses():
    cache = HistoryCache()
    stored = torch.full((2, 3, 3), 7.0, **F64)
    # keyframe 4 of scene a was the last batch, its LiDAR at x = 2 m
    cache.store([('a', 4)], stored[None], translation(2.0)[None])
    calls = []

    def compute(sub):
        calls.append(sub['imgs'][:, 0, 0, 0, 0, 0].tolist())
        n = sub['imgs'].shape[0]
        return dict(
            state=torch.zeros(n, 2, 3, 3, **F64),
            lidar2global=translation(10.0).expand(n, 4, 4))

    inputs = batch([9.0, 5.0])
    out = cache.gather(inputs, [('b', 0), ('a', 5)], compute)
    assert calls == [[0.0]]  # only sample 0 computed
    assert torch.equal(out['history'][1], stored)
    assert torch.equal(out['history'][0], torch.zeros(2, 3, 3, **F64))
    # current LiDAR -> the history's: 5 m - 2 m, and 9 m - 10 m
    assert torch.allclose(out['curr2prev'][1], translation(3.0))
    assert torch.allclose(out['curr2prev'][0], translation(-1.0))
    # no keys: everything computed, on the whole batch
    calls.clear()
    cache.gather(inputs, None, compute)
    assert calls == [[0.0, 1.0]]


def test_store_keeps_only_the_last_batch_detached():
    cache = HistoryCache()
    state = torch.ones(2, 1, 2, 2, requires_grad=True)
    cache.store([('a', 0), ('a', 1)], state * 2, torch.eye(4).expand(2, 4, 4))
    assert len(cache) == 2 and not cache[('a', 1)]['state'].requires_grad
    cache.store([('a', 2)], state[:1], torch.eye(4)[None])
    assert list(cache) == [('a', 2)] and cache.get(('a', 1)) is None
    cache.clear()
    assert len(cache) == 0
