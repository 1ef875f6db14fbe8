"""tools/infer.py and SurroundDepthInferencer on the synthetic world.

A randomly initialised tiny model writes every output (checked for
existence, size, layout and point count); a model whose prediction is the
true depth puts its points on the LiDAR returns; bad input is one line and
writes nothing; the inferencer called from Python gives the depth maps the
tool writes.
"""
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import mmcv
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.registry import init_default_scope
from mmengine.structures import PixelData

from projects.bevscope.apis import (SurroundDepthInferencer, checkpoint_name,
                                    folder_inputs, sample_folder, split_inputs)
from projects.bevscope.models import SurroundDepthDataPreprocessor
from projects.bevscope.synthetic import load_dense_depth
from projects.bevscope.utils import InferError, load_config
from projects.bevscope.visualization import colourise_depth, read_ply
import tiny

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'
SIZE = (64, 96)  # network input of the tiny model
RANGE = (5.0, 80.0)  # the default colour range
EVAL = (0.1, 80.0)  # the config's evaluation range
CAMS = [
    'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
    'CAM_BACK_LEFT', 'CAM_BACK_RIGHT'
]
SAMPLE_FILES = {f'depth_{c}.png'
                for c in CAMS
                } | {'mosaic.png', 'points.ply', 'bev.png', 'depth.npz'}

init_default_scope('mmdet3d')
infer = tiny.load_tool('infer')

TINY = tiny.synthetic_overrides()


def tiny_cfg(size=SIZE, **model):
    """The synthetic config with a tiny model and another input size."""
    cfg = load_config(str(CONFIG))
    cfg.merge_from_dict(dict(model=TINY))
    cfg.merge_from_dict(dict(model=model))
    dataset = cfg.test_dataloader.dataset
    dataset.pipeline = [
        dict(t, size=size) if t.type == 'SurroundResizeCrop' else t
        for t in dataset.pipeline
    ]
    return cfg


@pytest.fixture(scope='module')
def data_root(synthetic_infos, tmp_path_factory):
    """The synthetic world with its info files beside it (symlinks)."""
    root = tmp_path_factory.mktemp('infer_root')
    for folder in (synthetic_infos['data_root'], synthetic_infos['out_dir']):
        for entry in Path(folder).iterdir():
            if not (root / entry.name).exists():
                (root / entry.name).symlink_to(entry)
    return root


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    """A tiny config file and the checkpoint of its random model."""
    folder = tmp_path_factory.mktemp('infer_model')
    cfg = tiny_cfg()
    cfg.dump(str(folder / 'tiny.py'))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    model.init_weights()
    torch.save(dict(state_dict=model.state_dict()), folder / 'tiny.pth')
    return dict(config=str(folder / 'tiny.py'), ckpt=str(folder / 'tiny.pth'))


def val_scene(data_root):
    """Name of the val scene, its sample tokens in time order and their
    keyframe indices."""
    with open(data_root / 'bevscope_infos_val.pkl', 'rb') as f:
        infos = pickle.load(f)['data_list']
    with open(data_root / 'v1.0-mini' / 'scene.json') as f:
        names = {s['token']: s['name'] for s in json.load(f)}
    scene = infos[0]['scene_token']
    samples = sorted((i for i in infos if i['scene_token'] == scene),
                     key=lambda i: i['frame_idx'])
    return (names[scene], [i['token'] for i in samples],
            [i['frame_idx'] for i in samples])


def read_rgb(path):
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img[..., ::-1]


def test_every_output_of_a_scene(tiny, data_root, tmp_path, capsys):
    scene, tokens, frames = val_scene(data_root)
    out = tmp_path / 'out'
    argv = [
        tiny['config'], tiny['ckpt'], '--out',
        str(out), '--data-root',
        str(data_root), '--scene', scene, '--batch-size', '3', '--num-workers',
        '0', '--device', 'cpu'
    ]
    written = infer.main(argv)
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed == written  # one line per file (progress: stderr)
    # folders <keyframe>_<token>: listed by name, they are in time order
    folders = [f'{k:03d}_{t}' for k, t in zip(frames, tokens)]
    assert frames == sorted(frames) and sorted(folders) == folders
    assert sorted(
        p.name for p in out.iterdir()) == sorted(folders) + [f'{scene}.mp4']
    # each picture's title names the scene, keyframe, sample and checkpoint
    items = split_inputs(
        load_config(tiny['config']),
        data_root=str(data_root),
        scene=scene,
        checkpoint=checkpoint_name(tiny['ckpt']))
    assert items['names'] == folders
    for title, token, k in zip(items['titles'], tokens, frames):
        for part in (scene, f'keyframe {k}', token, 'checkpoint '
                     f'{Path(tiny["ckpt"]).parent.name}/tiny.pth'):
            assert part in title
    h, w = SIZE
    ori_h, ori_w = 90, 160  # the fixture world's images
    for folder in (out / f for f in folders):
        assert {p.name
                for p in folder.iterdir()} == SAMPLE_FILES | {'error.png'}
        depth = np.load(folder / 'depth.npz')
        assert sorted(depth.files) == sorted(CAMS)
        for cam in CAMS:
            assert depth[cam].shape == SIZE
            # at the original size (default --depth-size): the prediction
            # upsampled bilinearly, pixel centres aligned
            png = read_rgb(folder / f'depth_{cam}.png').astype(int)
            assert png.shape[0] == ori_h and ori_w + 10 < png.shape[1]
            up = F.interpolate(
                torch.from_numpy(depth[cam])[None, None], (ori_h, ori_w),
                mode='bilinear',
                align_corners=False)[0, 0].numpy()
            diff = np.abs(png[:, :ori_w] - colourise_depth(up, RANGE))
            # equal but where float rounding moves a colour-table step
            assert (diff.max(-1) == 0).mean() > 0.99 and diff.max() <= 8
        mosaic = read_rgb(folder / 'mosaic.png')
        # the title above three blocks of 2 x 3 tiles: images, prediction
        # and (the tiny world has dense depth) the true depth
        band = mosaic.shape[0] - 6 * h
        assert band > 0 and 3 * w < mosaic.shape[1] < 4 * w
        assert mosaic[:band].any()
        mosaic = mosaic[band:]
        # CAM_FRONT in the middle of the first row, its depth below
        assert np.array_equal(mosaic[2 * h:3 * h, w:2 * w],
                              colourise_depth(depth['CAM_FRONT'], RANGE))
        assert np.array_equal(mosaic[3 * h:4 * h, 2 * w:3 * w],
                              colourise_depth(depth['CAM_BACK_RIGHT'], RANGE))
        true_front = mosaic[4 * h:5 * h, w:2 * w]
        assert not np.array_equal(true_front, mosaic[2 * h:3 * h, w:2 * w])
        assert (true_front[h // 2:] > 0).any()  # the road has depth
        xyz, rgb = read_ply(folder / 'points.ply')
        valid = sum(
            ((d > EVAL[0]) & (d < EVAL[1])).sum() for d in depth.values())
        assert len(xyz) == len(rgb) == valid > 0
        bev = read_rgb(folder / 'bev.png')
        assert bev.shape[1] == 800 and bev.shape[0] > 800  # title, legend
        error = read_rgb(folder / 'error.png')
        assert error.shape[0] > 2 * h and error.shape[1] > 3 * w
    # the image row shows the network input of CAM_FRONT
    with open(data_root / 'bevscope_infos_val.pkl', 'rb') as f:
        info = next(
            i for i in pickle.load(f)['data_list'] if i['token'] == tokens[0])
    front = mmcv.imread(
        str(data_root / info['images']['CAM_FRONT']['img_path']),
        channel_order='rgb')
    front = mmcv.imresize(front, (w, h)).astype(int)
    first = read_rgb(out / folders[0] / 'mosaic.png')[band:]
    tile = first[h // 2:h, w:2 * w]
    assert np.abs(tile.astype(int) - front[h // 2:]).max() <= 1
    video = cv2.VideoCapture(str(out / f'{scene}.mp4'))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == len(tokens)
    width = mosaic.shape[1] + mosaic.shape[1] % 2  # padded to even
    assert video.get(cv2.CAP_PROP_FRAME_WIDTH) == width
    # the frames are the titled mosaics
    height = band + 6 * h
    assert video.get(cv2.CAP_PROP_FRAME_HEIGHT) == height + height % 2


class TrueDepthModel:
    """Predicts the synthetic world's true depth (network input = image)."""

    def __init__(self, data_root):
        self.data_root = str(data_root)
        self.preprocessor = SurroundDepthDataPreprocessor()

    def test_step(self, batch):
        data = self.preprocessor(batch)
        for sample in data['data_samples']:
            depth = np.stack([
                load_dense_depth(self.data_root, path)
                for path in sample.metainfo['img_path']
            ])
            sample.pred_depth = PixelData(depth=torch.from_numpy(depth))
        return data['data_samples']


def test_true_depth_lands_on_the_lidar_points(data_root, tmp_path):
    """Points of the true depth map sit at the LiDAR returns (ego frame).

    The LiDAR returns of the keyframe go into each camera with the info
    file's ``lidar2cam``; where the true depth of the pixel they hit agrees
    (same surface), the .ply point of that pixel (points in camera order,
    then row-major over valid pixels) must be the return, taken to the
    keyframe's ego frame by ``lidar2ego``. Leaving out each camera's own
    ego pose (cameras fire up to 50 ms before the LiDAR) puts the median
    error at ~2 % of the distance; pixel rounding alone gives ~0.4 %.
    """
    cfg = tiny_cfg(size=(90, 160))  # the fixture's images: no resize
    out = tmp_path / 'out'
    args = infer.parse_args([
        'cfg', 'ckpt', '--out',
        str(out), '--data-root',
        str(data_root), '--num-samples', '2', '--num-workers', '0'
    ])
    items = split_inputs(cfg, data_root=str(data_root), num_samples=2)
    with pytest.warns(UserWarning, match='Checkpoint is not loaded'):
        inferencer = SurroundDepthInferencer(cfg, device='cpu')
    inferencer.model = TrueDepthModel(data_root)  # the prediction: truth
    assert inferencer.eval_range == EVAL
    infer.run(inferencer, items, str(out), args)
    subset = items['dataset']
    for idx in subset.indices:
        info = subset.dataset.get_data_info(idx)
        lidar = Path(info['lidar_points']['lidar_path'])
        lidar = lidar if lidar.is_absolute() else data_root / lidar
        pts = np.fromfile(lidar, np.float32).reshape(-1, 5)[:, :3]
        homo = np.c_[pts.astype(np.float64), np.ones(len(pts))]
        ego = (homo @ np.array(info['lidar_points']['lidar2ego']).T)[:, :3]
        folder = sample_folder(info['frame_idx'], info['token'])
        xyz, _ = read_ply(out / folder / 'points.ply')
        errors, offset = [], 0
        for cam in CAMS:
            img = info['images'][cam]
            depth = load_dense_depth(str(data_root), img['img_path'])
            valid = (depth > EVAL[0]) & (depth < EVAL[1])
            index = np.full(depth.shape, -1)
            index[valid] = offset + np.arange(valid.sum())
            offset += valid.sum()
            cam_pts = homo @ np.array(img['lidar2cam']).T
            ahead = cam_pts[:, 2] > 1.0
            z = cam_pts[ahead, 2]
            uvw = cam_pts[ahead, :3] @ np.array(img['cam2img'])[:3, :3].T
            u = np.round(uvw[:, 0] / z).astype(int)
            v = np.round(uvw[:, 1] / z).astype(int)
            inside = (u >= 0) & (u < depth.shape[1]) & (v >= 0) & (
                v < depth.shape[0])
            u, v, z, target = u[inside], v[inside], z[inside], ego[ahead][
                inside]
            same = (np.abs(depth[v, u] - z) < 0.02 * z) & (index[v, u] >= 0)
            assert same.sum() > 200, cam
            got = xyz[index[v[same], u[same]]]
            errors.append(np.linalg.norm(got - target[same], axis=1) / z[same])
        assert offset == len(xyz)  # as many points as valid pixels
        errors = np.concatenate(errors)
        assert np.median(errors) < 0.01
        assert np.percentile(errors, 90) < 0.03


def make_images_folder(data_root, folder, num_frames=2):
    """Six camera folders of val frames and a nuScenes calibration file."""
    with open(data_root / 'bevscope_infos_val.pkl', 'rb') as f:
        infos = pickle.load(f)['data_list'][:num_frames]
    tables = data_root / 'v1.0-mini'
    sensors = {
        s['token']: s['channel']
        for s in json.loads((tables / 'sensor.json').read_text())
    }
    calib = {}
    for record in json.loads((tables / 'calibrated_sensor.json').read_text()):
        calib.setdefault(sensors[record['sensor_token']], record)
    for cam in CAMS:
        (folder / cam).mkdir(parents=True)
        for k, info in enumerate(infos):
            shutil.copy(data_root / info['images'][cam]['img_path'],
                        folder / cam / f'{k:03d}.jpg')
    (folder / 'calibration.json').write_text(
        json.dumps({cam: calib[cam]
                    for cam in CAMS}))
    return folder


def test_own_camera_folders(tiny, data_root, tmp_path):
    folder = make_images_folder(data_root, tmp_path / 'mine')
    out = tmp_path / 'out'
    infer.main([
        tiny['config'], tiny['ckpt'], '--out',
        str(out), '--images',
        str(folder), '--num-workers', '0', '--depth-size', 'input'
    ])
    assert sorted(p.name
                  for p in out.iterdir()) == ['frame_000000', 'frame_000001']
    for frame in out.iterdir():
        # no ground truth: no error map
        assert {p.name for p in frame.iterdir()} == SAMPLE_FILES
        depth = np.load(frame / 'depth.npz')
        for cam in CAMS:  # --depth-size input: the network's resolution
            png = read_rgb(frame / f'depth_{cam}.png')
            assert png.shape[0] == SIZE[0]
            assert np.array_equal(png[:, :SIZE[1]],
                                  colourise_depth(depth[cam], RANGE))
        xyz, _ = read_ply(frame / 'points.ply')
        assert len(xyz) == sum(
            ((d > EVAL[0]) & (d < EVAL[1])).sum() for d in depth.values())
    shutil.rmtree(folder / 'CAM_BACK_LEFT')
    with pytest.raises(SystemExit) as err:
        infer.main([
            tiny['config'], tiny['ckpt'], '--out',
            str(tmp_path / 'out2'), '--images',
            str(folder)
        ])
    assert err.value.code.startswith('error: ')
    assert 'no folder for camera CAM_BACK_LEFT' in err.value.code
    assert '\n' not in err.value.code
    assert not (tmp_path / 'out2').exists()


def test_bad_input_is_one_line_and_writes_nothing(tiny, data_root, tmp_path):
    out = tmp_path / 'out'
    common = ['--out', str(out), '--data-root', str(data_root)]
    # the command line: stderr is that one line
    result = subprocess.run(
        [
            sys.executable, 'tools/infer.py', tiny['config'], tiny['ckpt'],
            '--sample-token', 'nope'
        ] + common,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300)
    assert result.returncode == 1 and result.stdout == ''
    assert result.stderr.startswith("error: sample token(s) ['nope'] not in")
    assert result.stderr.count('\n') == 1, result.stderr
    with pytest.raises(SystemExit) as err:
        infer.main([tiny['config'], tiny['ckpt'], '--sample-token', 'nope'] +
                   common)
    assert "sample token(s) ['nope'] not in" in err.value.code
    # a checkpoint of the camera-only architecture
    camera_only = MODELS.build(tiny_cfg(bev_encoder=None, img_neck=None).model)
    ckpt = tmp_path / 'camera_only.pth'
    torch.save(dict(state_dict=camera_only.state_dict()), ckpt)
    with pytest.raises(SystemExit) as err2:
        infer.main([tiny['config'], str(ckpt)] + common)
    assert 'another architecture' in err2.value.code
    assert str(ckpt) in err2.value.code
    with pytest.raises(SystemExit) as err3:
        infer.main([tiny['config'], tiny['ckpt'], '--scene', 'scene-9999'] +
                   common)
    assert 'scene "scene-9999" not in' in err3.value.code
    # a mistyped data root is named, not handed to create_data.py
    typo = tmp_path / 'nuscense'
    with pytest.raises(SystemExit) as err4:
        infer.main([
            tiny['config'], tiny['ckpt'], '--out',
            str(out), '--data-root',
            str(typo)
        ])
    assert err4.value.code.startswith(
        f'error: data root {typo} (split "val") not found; check the path')
    for e in (err, err2, err3, err4):
        assert e.value.code.startswith('error: ')
        assert '\n' not in e.value.code
    assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == ['camera_only.pth']


def test_inferencer_from_python(tiny, data_root, tmp_path):
    """``SurroundDepthInferencer(config, checkpoint)(infos)`` gives each
    camera's depth map, the very maps tools/infer.py writes."""
    folder = make_images_folder(data_root, tmp_path / 'mine', num_frames=1)
    out = tmp_path / 'out'
    infer.main([
        tiny['config'], tiny['ckpt'], '--out',
        str(out), '--images',
        str(folder), '--num-workers', '0', '--device', 'cpu'
    ])
    inferencer = SurroundDepthInferencer(
        tiny['config'], tiny['ckpt'], device='cpu')
    assert inferencer.cam_names == CAMS
    infos = folder_inputs(inferencer.cfg, str(folder))['dataset']
    result = inferencer(infos)
    assert len(result['predictions']) == 1
    pred = result['predictions'][0]
    assert pred['token'] == 'frame_000000' and pred['cam_names'] == CAMS
    assert pred['depth'].shape == (len(CAMS), ) + SIZE
    written = np.load(out / 'frame_000000' / 'depth.npz')
    for i, cam in enumerate(CAMS):
        assert np.array_equal(pred['depth'][i], written[cam])
    samples = inferencer(infos[0], return_datasamples=True)['predictions']
    assert torch.equal(samples[0].pred_depth.depth,
                       torch.from_numpy(pred['depth']))
    # a checkpoint that is not there is said, not a traceback
    with pytest.raises(InferError, match='checkpoint not found'):
        SurroundDepthInferencer(tiny['config'], str(tmp_path / 'none.pth'))
