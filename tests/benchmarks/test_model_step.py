"""The model benchmark's sizes, runs, batch and worker processes."""
import sys

import numpy as np
import pytest
import torch
from mmengine.config import Config

from projects.bevscope.benchmarks import (BOXES_PER_CLASS, config_name,
                                          default_sizes, frame_time,
                                          history_ids, measure_model,
                                          model_worker_command, parse_size,
                                          plan, rig_batch, run_model_worker,
                                          samples)
import tiny


def test_sizes_are_hxw_divisible_by_32():
    assert parse_size('352x640') == (352, 640)
    assert parse_size('64X96') == (64, 96)
    with pytest.raises(SystemExit, match="size '352' is not HxW"):
        parse_size('352')
    with pytest.raises(SystemExit, match='size 100x640 must be divisible'):
        parse_size('100x640')


def test_default_sizes_and_names():
    assert default_sizes(Config(
        dict(img_size=(96, 160)))) == ['96x160', '352x640']
    assert default_sizes(Config({})) == ['352x640']
    assert config_name('configs/bevscope_bevdet_synthetic.py') == \
        'bevdet_synthetic'
    assert config_name('/tmp/tiny_bevformer.py') == 'tiny_bevformer'


def test_plan_runs_camera_only_first_per_size():
    runs = plan(['a/bevscope_x.py', 'b/y.py'], ['64x96', '32x64', '64x96'])
    assert list(runs) == [
        ('64x96', 'a/bevscope_x.py', 'camera-only', 'camera-only'),
        ('64x96', 'a/bevscope_x.py', 'bev', 'x'),
        ('64x96', 'b/y.py', 'bev', 'y'),
        ('32x64', 'a/bevscope_x.py', 'camera-only', 'camera-only'),
        ('32x64', 'a/bevscope_x.py', 'bev', 'x'),
        ('32x64', 'b/y.py', 'bev', 'y'),
    ]
    # a bad size fails when its turn comes, after the sizes before it
    runs = plan(['x.py'], ['64x96', '65x96'])
    assert next(runs)[0] == '64x96'
    next(runs)
    with pytest.raises(SystemExit, match='65x96 must be divisible'):
        next(runs)


def test_worker_command_passes_the_options_on():
    assert model_worker_command('tool.py', 'c.py', '64x96', 'bev') == [
        sys.executable, 'tool.py', '--config', 'c.py', '--iters', '3',
        '--device', 'cpu', '--worker', '64x96', 'bev', '--clock', 'wall'
    ]
    cmd = model_worker_command(
        'tool.py',
        'c.py',
        '64x96',
        'camera-only',
        iters=1,
        device='cuda',
        clock='cpu',
        threads=2,
        train=False,
        profile=5,
        amp=True)
    assert cmd[2:] == [
        '--config', 'c.py', '--iters', '1', '--device', 'cuda', '--worker',
        '64x96', 'camera-only', '--threads', '2', '--clock', 'cpu',
        '--no-train', '--profile', '5', '--amp'
    ]


def test_run_worker_reads_the_last_json_line(tmp_path):
    ok = [
        sys.executable, '-c', 'print("{\\"a\\": 1}"); print("log")'
        '; print("{\\"a\\": 2}")'
    ]
    assert run_model_worker(ok, str(tmp_path), 'x') == {'a': 2}
    silent = [sys.executable, '-c', 'print("no result")']
    with pytest.raises(SystemExit, match='benchmark of c 64x96 bev failed'):
        run_model_worker(silent, str(tmp_path), 'c 64x96 bev')
    failed = [sys.executable, '-c', 'import sys; sys.exit("boom")']
    with pytest.raises(SystemExit, match='boom'):
        run_model_worker(failed, str(tmp_path), 'x')


def test_history_frame_goes_last_one_keyframe_back():
    loader = Config(dict(dataset=dict(frame_ids=[0, -1, 1])))
    assert history_ids(loader) == [0, -1, 1]
    loader.dataset.history_frame = 'prev_keyframe'
    assert history_ids(loader) == [0, -1, 1, 'prev_keyframe']
    assert [frame_time(f)
            for f in (0, -1, 1, 'prev_keyframe')] == [0.0, -1.0, 1.0, -6]


def test_rig_batch_geometry():
    """lidar2img maps the LiDAR to each camera's pixels at the key frame;
    the ego moves 5 m forward per frame; a point on a camera's optical
    axis lands on its principal point, inside the image."""
    cams = ['CAM_FRONT', 'CAM_BACK_LEFT']
    ids = [0, -1, 'prev_keyframe']
    batch = rig_batch(cams, ids, 64, 96, 'cpu')
    assert batch['imgs'].shape == (1, 2, 3, 3, 64, 96)
    assert batch['cam2img'].shape == (1, 2, 3, 4, 4)
    np.testing.assert_allclose(batch['ego2global'][0, 0, :, 0, 3],
                               [0.0, -5.0, -30.0])
    cam2img, cam2ego = batch['cam2img'][0, :, 0], batch['cam2ego'][0, :, 0]
    expected = cam2img @ torch.linalg.inv(cam2ego) @ batch['lidar2ego'][0]
    torch.testing.assert_close(batch['lidar2img'][0], expected)
    axis = cam2ego @ torch.tensor([0., 0., 10., 1.])  # ego frame, (N, 4)
    pix = cam2img @ torch.linalg.inv(cam2ego) @ axis[..., None]
    uv = pix[:, :2, 0] / pix[:, 2:3, 0]
    torch.testing.assert_close(uv, cam2img[:, :2, 2])
    assert ((uv[:, 0] > 0) & (uv[:, 0] < 96) & (uv[:, 1] > 0) &
            (uv[:, 1] < 64)).all()


def test_samples_carry_boxes_for_a_detection_head():
    plain, = samples(['CAM_FRONT'], [0, -1], 64, 96, frame_idx=3)
    assert plain.metainfo['frame_idx'] == 3
    assert 'gt_instances_3d' not in plain
    joint, = samples(['CAM_FRONT'], [0, -1], 64, 96, num_classes=2)
    boxes = joint.gt_instances_3d
    assert len(boxes) == 2 * BOXES_PER_CLASS
    assert boxes.labels_3d.bincount().tolist() == [BOXES_PER_CLASS] * 2
    assert (boxes.bboxes_3d.tensor[:, :2].abs() <= 40).all()


def test_amp_worker_times_both_steps(tmp_path):
    """One measurement with ``amp`` on the synthetic BEVFormer config
    shrunk to the tiny sizes: both steps run and are reported, with the
    CPU's bf16 support named."""
    config = tmp_path / 'tiny_bevformer.py'
    config.write_text(
        f"_base_ = ['{tiny.CONFIGS / 'bevscope_bevformer_synthetic.py'}']\n"
        f'model = {tiny.synthetic_overrides()!r}\n')
    result = measure_model(
        str(config), '64x96', 'bev', iters=1, threads=1, amp=True)
    assert result['train'] > 0 and result['train_amp'] > 0
    assert result['amp'].startswith('bf16: ')
    assert 'cached' in result  # BEVFormer's history cache
