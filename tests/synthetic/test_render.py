"""Geometry of the rendered data: boxes, LiDAR, depth and photometry agree."""
import os.path as osp

import cv2
import numpy as np
import pytest
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud
from nuscenes.utils.geometry_utils import BoxVisibility, view_points
from pyquaternion import Quaternion

from projects.bevscope.synthetic import (CAMERA_NAMES, load_dense_depth,
                                         load_instance_mask,
                                         load_instance_table)


@pytest.fixture(scope='module')
def nusc(synthetic_root):
    return NuScenes(
        version='v1.0-mini', dataroot=synthetic_root, verbose=False)


def _pose(rec):
    mat = np.eye(4)
    mat[:3, :3] = Quaternion(rec['rotation']).rotation_matrix
    mat[:3, 3] = rec['translation']
    return mat


def _world_from_sensor(nusc, sd):
    """sensor -> ego at the sample_data's own time -> global, (4, 4)."""
    cs = nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
    ego = nusc.get('ego_pose', sd['ego_pose_token'])
    return _pose(ego) @ _pose(cs)


def _intrinsic(nusc, sd):
    cs = nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
    return np.array(cs['camera_intrinsic'])


def _image(nusc, sd):
    img = cv2.imread(osp.join(nusc.dataroot, sd['filename']))
    assert img is not None, sd['filename']
    return img.astype(np.float32)


def _bilinear(img, u, v):
    """Sample (H, W[, C]) at float pixel coordinates (pixel centres)."""
    h, w = img.shape[:2]
    u0 = np.clip(np.floor(u).astype(int), 0, w - 2)
    v0 = np.clip(np.floor(v).astype(int), 0, h - 2)
    a, b = u - u0, v - v0
    if img.ndim == 3:
        a, b = a[:, None], b[:, None]
    return ((img[v0, u0] * (1 - a) + img[v0, u0 + 1] * a) * (1 - b) +
            (img[v0 + 1, u0] * (1 - a) + img[v0 + 1, u0 + 1] * a) * b)


def test_boxes_of_visible_objects_project_onto_them(nusc, synthetic_root):
    table = load_instance_table(synthetic_root)
    checked = 0
    for sample in nusc.sample:
        for cam in CAMERA_NAMES:
            sd = nusc.get('sample_data', sample['data'][cam])
            mask = load_instance_mask(synthetic_root, sd['filename'])
            _, boxes, k = nusc.get_sample_data(
                sd['token'], box_vis_level=BoxVisibility.ANY)
            by_inst = {
                nusc.get('sample_annotation', b.token)['instance_token']: b
                for b in boxes
            }
            for index in np.unique(mask[mask > 0]):
                info = table[int(index)]
                vs, us = np.nonzero(mask == index)
                if len(us) < 10:
                    continue
                box = by_inst.get(info['instance_token'])
                # Everything visible within 40 m is annotated and returned.
                depth = load_dense_depth(synthetic_root, sd['filename'])
                if box is None:
                    assert np.median(depth[vs, us]) > 40.0, info
                    continue
                corners = box.corners()
                if corners[2].min() < 0.5:
                    continue
                pix = view_points(corners, k, normalize=True)
                # Moving objects moved between the camera's and the
                # LiDAR's (annotation) timestamps, up to 50 ms.
                tol = 1.5
                if info['moving']:
                    tol += 0.05 * info['speed'] * k[0, 0] / corners[2].min()
                assert us.min() >= pix[0].min() - tol
                assert us.max() <= pix[0].max() + tol
                assert vs.min() >= pix[1].min() - tol
                assert vs.max() <= pix[1].max() + tol
                checked += 1
    assert checked > 10


def _lidar_in_camera(nusc, lidar_sd, cam_sd):
    """LiDAR points in the camera at its own time, the devkit's chain."""
    pc = LidarPointCloud.from_file(
        osp.join(nusc.dataroot, lidar_sd['filename']))
    cs = nusc.get('calibrated_sensor', lidar_sd['calibrated_sensor_token'])
    pc.rotate(Quaternion(cs['rotation']).rotation_matrix)
    pc.translate(np.array(cs['translation']))
    pose = nusc.get('ego_pose', lidar_sd['ego_pose_token'])
    pc.rotate(Quaternion(pose['rotation']).rotation_matrix)
    pc.translate(np.array(pose['translation']))
    pose = nusc.get('ego_pose', cam_sd['ego_pose_token'])
    pc.translate(-np.array(pose['translation']))
    pc.rotate(Quaternion(pose['rotation']).rotation_matrix.T)
    cs = nusc.get('calibrated_sensor', cam_sd['calibrated_sensor_token'])
    pc.translate(-np.array(cs['translation']))
    pc.rotate(Quaternion(cs['rotation']).rotation_matrix.T)
    return pc.points[:3]


def _depth_error(nusc, root, lidar_sd, cam_sd, points):
    """Relative error of LiDAR depth vs dense depth at static pixels."""
    depth = load_dense_depth(root, cam_sd['filename'])
    mask = load_instance_mask(root, cam_sd['filename'])
    h, w = depth.shape
    pix = view_points(points, _intrinsic(nusc, cam_sd), normalize=True)
    z = points[2]
    ok = (z > 1.0) & (pix[0] >= 0) & (pix[0] <= w - 1) & (pix[1] >= 0) & (
        pix[1] <= h - 1)
    u, v, z = pix[0, ok], pix[1, ok], z[ok]
    u0 = np.clip(np.floor(u).astype(int), 0, w - 2)
    v0 = np.clip(np.floor(v).astype(int), 0, h - 2)
    quad = np.stack([
        depth[v0, u0], depth[v0, u0 + 1], depth[v0 + 1, u0], depth[v0 + 1,
                                                                   u0 + 1]
    ])
    inst = np.stack([
        mask[v0, u0], mask[v0, u0 + 1], mask[v0 + 1, u0], mask[v0 + 1, u0 + 1]
    ])
    # Smooth static surface under the point: all four neighbours agree.
    smooth = (quad.min(0) > 0) & (quad.max(0) < 1.03 * quad.min(0)) & (
        inst.max(0) == 0)
    dense = _bilinear(depth, u, v)
    return np.abs(dense - z)[smooth] / z[smooth]


def test_lidar_agrees_with_dense_depth(nusc, synthetic_root):
    errors, wrong = [], []
    for sample in nusc.sample:
        lidar = nusc.get('sample_data', sample['data']['LIDAR_TOP'])
        for cam in CAMERA_NAMES:
            cam_sd = nusc.get('sample_data', sample['data'][cam])
            points = _lidar_in_camera(nusc, lidar, cam_sd)
            errors.append(
                _depth_error(nusc, synthetic_root, lidar, cam_sd, points))
            # Control: ignoring the ego motion between the LiDAR and the
            # camera timestamps must be visibly wrong.
            stale = dict(cam_sd, ego_pose_token=lidar['ego_pose_token'])
            wrong.append(
                _depth_error(nusc, synthetic_root, lidar, stale,
                             _lidar_in_camera(nusc, lidar, stale)))
    errors, wrong = np.concatenate(errors), np.concatenate(wrong)
    assert len(errors) > 1000
    assert np.median(errors) < 5e-4
    assert np.quantile(errors, 0.95) < 2e-3
    # (The road and the walls along the street are invariant to the ego's
    # motion, so the control fails on the other surfaces.)
    assert np.mean(wrong > 5e-3) > 5 * np.mean(errors > 5e-3)


def _warp(nusc, root, tgt, src, depth_factor):
    """Warp ``src`` into ``tgt`` with the true poses and (scaled) depth.

    Returns:
        dict: for the target pixels with depth that the true depth warps
        inside the source image: ``err`` mean absolute RGB error with the
        true depth (M,), ``err_scaled`` with the depth times
        ``depth_factor`` (M,) (NaN where that warp leaves the image),
        ``instance`` (M,) and ``consistent`` (M,) bool: the source's true
        depth agrees with the warped depth (the same smooth surface: no
        occlusion, no depth edge, no motion).
    """
    img_t, img_s = _image(nusc, tgt), _image(nusc, src)
    depth = load_dense_depth(root, tgt['filename'])
    depth_s = load_dense_depth(root, src['filename'])
    inst = load_instance_mask(root, tgt['filename'])
    k_t, k_s = _intrinsic(nusc, tgt), _intrinsic(nusc, src)
    src_from_tgt = np.linalg.inv(_world_from_sensor(nusc, src)) @ \
        _world_from_sensor(nusc, tgt)
    h, w = depth.shape
    v, u = np.nonzero(depth > 0)
    rays = np.linalg.inv(k_t) @ np.stack([u, v, np.ones_like(u)])
    out = []
    for factor in (1.0, depth_factor):
        pts = src_from_tgt[:3, :3] @ (rays * depth[v, u] * factor) + \
            src_from_tgt[:3, 3:]
        us, vs = (k_s @ pts)[:2] / pts[2]
        inside = (pts[2] > 0.5) & (us >= 0) & (us <= w - 1) & (vs >= 0) & (
            vs <= h - 1)
        err = np.abs(_bilinear(img_s, us, vs) - img_t[v, u]).mean(1)
        out.append((np.where(inside, err, np.nan), inside, us, vs, pts[2]))
    (err, inside, us, vs, z), (err_scaled, *_) = out
    # Bilinear depth is exact on a smooth surface, off at edges.
    consistent = np.abs(_bilinear(depth_s, us, vs) - z) < 0.02 * z
    return dict(
        err=err[inside],
        err_scaled=err_scaled[inside],
        instance=inst[v, u][inside],
        consistent=consistent[inside])


def _warps(nusc, root, source):
    """Warps of every keyframe image from its ``source`` frame, joined."""
    parts = []
    for sample in nusc.sample:
        for cam in CAMERA_NAMES:
            tgt = nusc.get('sample_data', sample['data'][cam])
            if source == 'sweep' and tgt['prev']:
                src = nusc.get('sample_data', tgt['prev'])
            elif source == 'keyframe' and sample['prev']:
                prev = nusc.get('sample', sample['prev'])
                src = nusc.get('sample_data', prev['data'][cam])
            else:
                continue
            parts.append(_warp(nusc, root, tgt, src, 1.5))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def test_true_depth_and_motion_reproduce_the_previous_frame(
        nusc, synthetic_root):
    table = load_instance_table(synthetic_root)
    sweep = _warps(nusc, synthetic_root, 'sweep')
    moving = np.isin(sweep['instance'],
                     [i for i, v in table.items() if v['moving']])
    static = (sweep['instance'] == 0)
    good = static & sweep['consistent']
    assert good.sum() > 10000 and moving.sum() > 100
    # Frame t-1 (12 Hz) warped with the true depth and ego motion
    # reproduces frame t on the static scene, up to interpolation at edges
    # and JPEG; the static scene is geometrically consistent except at
    # occlusions, while the moving objects are not ...
    assert sweep['err'][good].mean() < 4.0
    assert np.median(sweep['err'][good]) < 2.0
    assert sweep['consistent'][static].mean() > 0.9
    assert sweep['consistent'][moving].mean() < 0.6
    # ... and their photometric error under the static warp is large.
    assert sweep['err'][moving].mean() > 4 * sweep['err'][good].mean()
    # Over the keyframe interval (0.5 s), a depth 1.5x too large is far
    # worse than the true depth on the same static pixels.
    key = _warps(nusc, synthetic_root, 'keyframe')
    good = (key['instance'] == 0) & key['consistent'] & np.isfinite(
        key['err_scaled'])
    assert key['err_scaled'][good].mean() > 3 * key['err'][good].mean()
