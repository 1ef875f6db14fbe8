"""Geometry of the rendered data: boxes, LiDAR, depth and photometry agree."""
import json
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
from projects.bevscope.synthetic.camera import vignette
from projects.bevscope.synthetic.render import (AMBIENT, SUN, render_camera,
                                                sun_visibility)
from projects.bevscope.synthetic.world import MAT_BUILDING, Primitives


@pytest.fixture(scope='module')
def nusc(synthetic_root):
    return NuScenes(
        version='v1.0-mini', dataroot=synthetic_root, verbose=False)


@pytest.fixture(scope='module')
def effects(synthetic_root):
    with open(osp.join(synthetic_root, 'camera_effects.json')) as f:
        return json.load(f)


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


def _image(nusc, sd, effects=None):
    """BGR float image; with ``effects`` the recorded camera gains and
    vignetting divided out (the radiance, up to noise and JPEG)."""
    img = cv2.imread(osp.join(nusc.dataroot, sd['filename']))
    assert img is not None, sd['filename']
    img = img.astype(np.float32)
    if effects is not None:
        h, w = img.shape[:2]
        falloff = vignette(h, w, _intrinsic(nusc, sd), effects['vignetting'])
        gains = np.array(effects['gains'][sd['filename']])[::-1]
        img = img / (falloff[..., None] * gains).astype(np.float32)
    return img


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
            # Every annotation of the sample (the devkit's ANY filter drops
            # a bus beside the camera whose corners are all off-image).
            _, boxes, k = nusc.get_sample_data(
                sd['token'], box_vis_level=BoxVisibility.NONE)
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


def _warp(nusc, root, tgt, src, depth_factor, effects=None):
    """Warp ``src`` into ``tgt`` with the true poses and (scaled) depth.

    With ``effects`` both images have their camera model divided out.

    Returns:
        dict: for the target pixels with depth that the true depth warps
        inside the source image: ``err`` mean absolute RGB error with the
        true depth (M,), ``err_scaled`` with the depth times
        ``depth_factor`` (M,) (NaN where that warp leaves the image),
        ``instance`` (M,) and ``consistent`` (M,) bool: the source's true
        depth agrees with the warped depth (the same smooth surface: no
        occlusion, no depth edge, no motion), ``target`` and ``source``
        (M, 3) the target pixel and the warped source colour.
    """
    img_t, img_s = _image(nusc, tgt, effects), _image(nusc, src, effects)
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
    warped = _bilinear(img_s, us, vs)
    # Bilinear depth is exact on a smooth surface, off at edges.
    consistent = np.abs(_bilinear(depth_s, us, vs) - z) < 0.02 * z
    return dict(
        err=err[inside],
        err_scaled=err_scaled[inside],
        instance=inst[v, u][inside],
        consistent=consistent[inside],
        target=img_t[v, u][inside],
        source=warped[inside])


def _warps(nusc, root, source, effects):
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
            parts.append(_warp(nusc, root, tgt, src, 1.5, effects))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def test_true_depth_and_motion_reproduce_the_previous_frame(
        nusc, synthetic_root, effects):
    table = load_instance_table(synthetic_root)
    # The recorded camera model divided out: what is left between frames
    # is sensor noise, JPEG and interpolation at edges.
    sweep = _warps(nusc, synthetic_root, 'sweep', effects)
    moving = np.isin(sweep['instance'],
                     [i for i, v in table.items() if v['moving']])
    static = (sweep['instance'] == 0)
    good = static & sweep['consistent']
    assert good.sum() > 10000 and moving.sum() > 100
    # Two independent noise draws differ by about this much (mean absolute
    # difference of a channel at mid grey, in 8-bit levels).
    sigma = 255 * np.sqrt(effects['shot_noise']**2 * 0.5 +
                          effects['read_noise']**2)
    noise = 2 * sigma / np.sqrt(np.pi)
    # Frame t-1 (12 Hz) warped with the true depth and ego motion
    # reproduces frame t on the static scene up to that noise; the static
    # scene is geometrically consistent except at occlusions, while the
    # moving objects are not ...
    assert sweep['err'][good].mean() < 4.0 + noise
    assert np.median(sweep['err'][good]) < 2.0 + noise
    assert sweep['consistent'][static].mean() > 0.9
    assert sweep['consistent'][moving].mean() < 0.6
    # ... and their photometric error under the static warp is large.
    assert sweep['err'][moving].mean() > 4 * sweep['err'][good].mean()
    # Over the keyframe interval (0.5 s), a depth 1.5x too large is far
    # worse than the true depth on the same static pixels, beyond the noise
    # floor (the shadows of moving objects also cross static pixels).
    key = _warps(nusc, synthetic_root, 'keyframe', effects)
    good = (key['instance'] == 0) & key['consistent'] & np.isfinite(
        key['err_scaled'])
    assert key['err_scaled'][good].mean() - noise > 3 * (
        key['err'][good].mean() - noise)


NEIGHBOURS = [('CAM_FRONT', 'CAM_FRONT_LEFT'),
              ('CAM_FRONT', 'CAM_FRONT_RIGHT'),
              ('CAM_BACK_LEFT', 'CAM_FRONT_LEFT'),
              ('CAM_BACK_RIGHT', 'CAM_FRONT_RIGHT'),
              ('CAM_BACK', 'CAM_BACK_LEFT'), ('CAM_BACK', 'CAM_BACK_RIGHT')]


def test_neighbouring_cameras_differ_by_their_recorded_gains(
        nusc, synthetic_root, effects):
    """The same static surface seen by two cameras: the colours differ as
    recorded and agree once the recorded camera model is divided out."""
    spread = []
    for tgt_cam, src_cam in NEIGHBOURS:
        raw, fixed = [], []
        for sample in nusc.sample:
            tgt = nusc.get('sample_data', sample['data'][tgt_cam])
            src = nusc.get('sample_data', sample['data'][src_cam])
            for fx, acc in ((None, raw), (effects, fixed)):
                w = _warp(nusc, synthetic_root, tgt, src, 1.0, fx)
                keep = (w['instance'] == 0) & w['consistent']
                acc.append((w['source'][keep].sum(0), w['target'][keep].sum(0),
                            keep.sum()))
        assert sum(n for *_, n in raw) > 200, (tgt_cam, src_cam)
        ratio_raw = sum(a for a, _, _ in raw) / sum(b for _, b, _ in raw)
        ratio_fixed = sum(a for a, _, _ in fixed) / sum(b for _, b, _ in fixed)
        # Divided out (gains and vignetting), the two cameras agree.
        np.testing.assert_allclose(ratio_fixed, 1.0, rtol=0.03)
        spread.append(np.abs(np.log(ratio_raw)).max())
    # As recorded, they do not (a nuScenes-like rig, not 1/255 apart).
    assert max(spread) > 0.1, spread


def test_cast_shadows_darken_exactly_the_shadowed_ground():
    """A box on the road seen from above: the ground points whose ray to
    the sun meets the box (found by brute force) get ambient light only."""
    half = np.array([1.5, 1.0, 2.0])
    empty = np.zeros((0, 2))
    prims = Primitives(
        box_centre=np.array([[0.0, 30.0, 2.0]]),
        box_half=half[None],
        box_yaw=np.array([0.4]),
        box_material=np.array([MAT_BUILDING]),
        box_seed=np.array([7]),
        box_instance=np.zeros(1, int),
        cyl_centre=empty,
        cyl_z=empty,
        cyl_radius=np.zeros(0),
        cyl_yaw=np.zeros(0),
        cyl_material=np.zeros(0, int),
        cyl_seed=np.zeros(0, int),
        cyl_instance=np.zeros(0, int),
        ground_seed=3)
    # Looking straight down from 15 m (camera x east, y south, z down).
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.0, 30.0, 15.0]
    k = np.array([[120.0, 0, 79.5], [0, 120.0, 59.5], [0, 0, 1]])
    lit = render_camera(prims, pose, k, 120, 160, shadows=True)
    flat = render_camera(prims, pose, k, 120, 160, shadows=False)
    # Ground pixels around the box (the shadow is at most 4.6 m long).
    v, u = np.nonzero(np.abs(lit['depth'] - 15.0) < 1e-6)
    near = np.hypot(u - 79.5, v - 59.5) / 120.0 * 15.0 < 7.0
    v, u = v[near], u[near]
    point = np.stack([(u - 79.5) / 120.0 * 15.0, 30.0 -
                      (v - 59.5) / 120.0 * 15.0,
                      np.zeros(len(u))], 1)
    # Brute force: march along the sun ray through the box's height.
    steps = np.linspace(0.0, 2 * half[2] / SUN[2], 400)
    c, s = np.cos(0.4), np.sin(0.4)
    ray = point[:, None] + steps[None, :, None] * SUN
    rel = ray - prims.box_centre[0]
    lx = c * rel[..., 0] + s * rel[..., 1]
    ly = -s * rel[..., 0] + c * rel[..., 1]
    in_box = (np.abs(lx) <= half[0]) & (np.abs(ly) <= half[1]) & (
        np.abs(rel[..., 2]) <= half[2])
    shadowed = in_box.any(1)
    assert 200 < shadowed.sum() < 0.8 * len(shadowed)
    ratio = (lit['radiance'][v, u] / flat['radiance'][v, u]).mean(1)
    dark = AMBIENT / (AMBIENT + (1 - AMBIENT) * SUN[2])
    assert np.mean(np.abs(ratio[shadowed] - dark) < 1e-3) > 0.98
    assert np.mean(np.abs(ratio[~shadowed] - 1) < 1e-6) > 0.98
    # The same through the function the renderer uses.
    normals = np.tile([0.0, 0.0, 1.0], (len(point), 1))
    vis = sun_visibility(prims, point, normals)
    assert np.mean(vis == ~shadowed) > 0.99
