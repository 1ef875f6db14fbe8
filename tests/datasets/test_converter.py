"""The info files that tools/create_data.py writes, on the synthetic world."""
import os
from pathlib import Path

import mmengine
import numpy as np
import pytest
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud

from projects.bevscope.datasets.converters import (ADJACENT_KEYS, INFO_FORMAT,
                                                   INFO_VERSION,
                                                   create_surround_infos)
from projects.bevscope.datasets.converters.nuscenes_converter import \
    project_points
from projects.bevscope.synthetic import load_dense_depth, load_instance_mask

FRAME_FIELDS = ('img_path', 'height', 'width', 'timestamp',
                'sample_data_token', 'cam2img', 'cam2ego', 'ego2global')
INSTANCE_FIELDS = {
    'bbox_3d': 7,
    'velocity': 2,
}


@pytest.fixture(scope='module')
def infos(synthetic_infos):
    return {
        role: mmengine.load(synthetic_infos[role])
        for role in ('train', 'val')
    }


@pytest.fixture(scope='module')
def nusc(synthetic_infos):
    return NuScenes(
        version=synthetic_infos['version'],
        dataroot=synthetic_infos['data_root'],
        verbose=False)


def mat(value) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    assert arr.shape == (4, 4)
    np.testing.assert_allclose(arr[3], [0, 0, 0, 1])
    return arr


def test_info_fields_and_shapes(infos, synthetic_infos):
    root = Path(synthetic_infos['data_root'])
    for role, info_file in infos.items():
        meta = info_file['metainfo']
        assert meta['info_format'] == INFO_FORMAT
        assert meta['info_version'] == INFO_VERSION
        assert meta['split'] == role
        assert meta['version'] == synthetic_infos['version']
        assert info_file['data_list'], role
        cams = meta['cam_names']
        for idx, info in enumerate(info_file['data_list']):
            assert info['sample_idx'] == idx
            assert isinstance(info['frame_idx'],
                              int) and info['frame_idx'] >= 0
            assert info['scene_token'] and info['token']
            mat(info['ego2global'])
            mat(info['lidar_points']['lidar2ego'])
            assert (root / info['lidar_points']['lidar_path']).is_file()
            assert list(info['images']) == cams
            lidar2global = (
                mat(info['ego2global']) @ mat(
                    info['lidar_points']['lidar2ego']))
            for img in info['images'].values():
                frames = [img] + [img[k] for k in ADJACENT_KEYS.values()]
                for frame in frames:
                    if frame is None:
                        assert role != 'train'
                        continue
                    assert set(FRAME_FIELDS) <= set(frame)
                    assert (root / frame['img_path']).is_file()
                    for key in ('cam2img', 'cam2ego', 'ego2global'):
                        mat(frame[key])
                cam2global = mat(img['ego2global']) @ mat(img['cam2ego'])
                np.testing.assert_allclose(
                    mat(img['lidar2cam']),
                    np.linalg.inv(cam2global) @ lidar2global,
                    atol=1e-6)
            assert len(info['object_speeds']) == len(info['instances'])
            for inst in info['instances']:
                for key, size in INSTANCE_FIELDS.items():
                    assert len(inst[key]) == size
                assert isinstance(inst['bbox_label_3d'], int)
            if role == 'val':
                npz = Path(synthetic_infos['out_dir'],
                           info['sparse_depth_path'])
                assert npz.is_file()
                with np.load(npz) as data:
                    for cam in cams:
                        depth, boxes = data[f'depth/{cam}'], data[
                            f'boxes/{cam}']
                        assert depth.dtype == np.float32
                        assert depth.ndim == 2 and depth.shape[1] == 3
                        assert len(depth) > 0
                        assert boxes.ndim == 2 and boxes.shape[1] == 5
            else:
                assert 'sparse_depth_path' not in info
    leftovers = [
        p for p in os.listdir(synthetic_infos['out_dir']) if '.tmp' in p
    ]
    assert not leftovers


def test_adjacent_frames_are_devkit_prev_next(infos, nusc):
    for info in infos['val']['data_list'] + infos['train']['data_list']:
        sample = nusc.get('sample', info['token'])
        lidar_sd = nusc.get('sample_data', sample['data']['LIDAR_TOP'])
        assert info['lidar_points']['sample_data_token'] == lidar_sd['token']
        for cam, img in info['images'].items():
            sd = nusc.get('sample_data', sample['data'][cam])
            assert img['sample_data_token'] == sd['token']
            assert img['img_path'] == sd['filename']
            for key in ADJACENT_KEYS.values():
                if not sd[key]:
                    assert img[key] is None
                    continue
                adj = nusc.get('sample_data', sd[key])
                assert img[key]['sample_data_token'] == adj['token']
                assert img[key]['img_path'] == adj['filename']
                assert img[key]['timestamp'] == pytest.approx(
                    adj['timestamp'] / 1e6)
                pose = nusc.get('ego_pose', adj['ego_pose_token'])
                np.testing.assert_allclose(
                    np.asarray(img[key]['ego2global'])[:3, 3],
                    pose['translation'])
            # 12 Hz sweeps: the neighbours are about 1/12 s away
            if img['prev'] is not None:
                gap = img['timestamp'] - img['prev']['timestamp']
                assert 0.02 < gap < 0.2


def test_train_drops_unpaired_and_static_frames(infos):
    meta = infos['train']['metainfo']
    assert meta['frames_dropped']
    assert meta['num_samples'] == len(infos['train']['data_list'])
    assert (meta['num_keyframes'] -
            meta['num_samples'] == meta['num_no_adjacent'] +
            meta['num_static'])
    assert meta['num_no_adjacent'] + meta['num_static'] > 0
    for info in infos['train']['data_list']:
        for img in info['images'].values():
            here = np.asarray(img['ego2global'])[:3, 3]
            for key in ADJACENT_KEYS.values():
                there = np.asarray(img[key]['ego2global'])[:3, 3]
                assert np.linalg.norm(there - here) >= meta['min_ego_motion']
    # val keeps every keyframe (the evaluation protocol)
    val = infos['val']['metainfo']
    assert not val['frames_dropped']
    assert val['num_samples'] == val['num_keyframes']


def test_keyframe_adjacency(synthetic_infos, nusc, tmp_path):
    paths = create_surround_infos(
        synthetic_infos['data_root'],
        str(tmp_path),
        synthetic_infos['version'],
        adjacent='keyframe')
    data = mmengine.load(paths['val'])
    assert data['metainfo']['adjacent'] == 'keyframe'
    for info in data['data_list']:
        sample = nusc.get('sample', info['token'])
        for cam, img in info['images'].items():
            for key in ADJACENT_KEYS.values():
                if not sample[key]:
                    assert img[key] is None
                    continue
                neighbour = nusc.get('sample', sample[key])
                assert img[key]['sample_data_token'] == neighbour['data'][cam]
                assert img[key]['is_key_frame']


def test_sparse_depth_agrees_with_dense_depth(infos, synthetic_infos):
    """Static LiDAR points land on pixels whose true depth they carry."""
    root = synthetic_infos['data_root']

    def errors(gt, img):
        dense = load_dense_depth(root, img['img_path'])
        moving = load_instance_mask(root, img['img_path'])
        u, v = np.rint(gt[:, :2]).astype(int).T
        true = dense[v, u]
        static = (moving[v, u] == 0) & (true > 0)
        assert static.sum() > 100
        return (gt[static, 2] - true[static]) / true[static]

    comp, naive = [], []
    for info in infos['val']['data_list']:
        npz = np.load(
            Path(synthetic_infos['out_dir'], info['sparse_depth_path']))
        points = LidarPointCloud.from_file(
            str(Path(root, info['lidar_points']['lidar_path']))).points[:3].T
        for cam, img in info['images'].items():
            rel = errors(npz[f'depth/{cam}'], img)
            assert abs(np.median(rel)) < 0.003, cam  # unbiased
            assert np.median(np.abs(rel)) < 0.02, cam
            assert (np.abs(rel) < 0.05).mean() > 0.85, cam
            comp.append(rel)
            # without ego-motion compensation (camera at the LiDAR's pose)
            lidar2img = np.asarray(img['cam2img']) @ np.linalg.inv(
                np.asarray(img['cam2ego'])) @ np.asarray(
                    info['lidar_points']['lidar2ego'])
            naive.append(
                errors(
                    project_points(points, lidar2img, img['height'],
                                   img['width'], 1e-3), img))
    comp_err = np.abs(np.concatenate(comp)).mean()
    naive_err = np.abs(np.concatenate(naive)).mean()
    assert comp_err < 0.8 * naive_err
