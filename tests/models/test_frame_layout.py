"""Tests of the frames of a batch's T axis."""
import pytest
import torch
from mmdet3d.structures import Det3DDataSample

from projects.bevscope.models.frame_layout import (FRAME_KEYS, check_frame_ids,
                                                   split_partner)

IDS = [0, -1, 1, 'prev_keyframe', 'swap', 'swap_prev_keyframe']


def batch(frame_ids, n=2, h=32, w=64):
    """Inputs whose T entries hold their index, and one data sample."""
    t = len(frame_ids)
    index = torch.arange(t, dtype=torch.float32)
    inputs = {
        key: index.view(1, 1, t, 1, 1).expand(1, n, t, 4, 4).clone()
        for key in FRAME_KEYS if key not in ('imgs', 'imgs_raw')
    }
    for key in ('imgs', 'imgs_raw'):
        inputs[key] = index.view(1, 1, t, 1, 1, 1).expand(1, n, t, 3, h, w)
    inputs.update(
        lidar2img=torch.zeros(1, n, 4, 4),
        lidar2ego=torch.zeros(1, 4, 4),
        swap_lidar2img=torch.ones(1, n, 4, 4),
        swap_lidar2ego=torch.ones(1, 4, 4))
    sample = Det3DDataSample(
        metainfo=dict(frame_ids=list(frame_ids), cam_names=['A', 'B']))
    return inputs, [sample]


def test_the_partner_frames_come_off_the_t_axis():
    inputs, samples = batch(IDS)
    own, partner = split_partner(inputs, samples)
    for key in FRAME_KEYS:
        assert own[key].flatten(3)[0, 0, :, 0].tolist() == [0, 1, 2, 3]
        assert partner[key].flatten(3)[0, 0, :, 0].tolist() == [4, 5]
    # the partner's own LiDAR geometry replaces the sample's
    assert torch.equal(partner['lidar2img'], inputs['swap_lidar2img'])
    assert torch.equal(own['lidar2img'], inputs['lidar2img'])
    assert not any(key.startswith('swap_') for key in own)
    assert check_frame_ids(inputs, samples, ['A', 'B']) == [0, -1, 1]


def test_no_partner_frames():
    inputs, samples = batch(IDS[:4])
    own, partner = split_partner(inputs, samples)
    assert own is inputs and partner is None
    with pytest.raises(ValueError, match='set bev_swap_seed'):
        split_partner(inputs, samples, required=True)
    assert check_frame_ids(inputs, samples, ['A', 'B']) == [0, -1, 1]
    with pytest.raises(ValueError, match='configured for 3'):
        check_frame_ids(inputs, samples, ['A', 'B', 'C'])
