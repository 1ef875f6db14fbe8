"""Properties of the pure tensor geometry."""
import json
import math
import os.path as osp

import cv2
import numpy as np
import pytest
import torch
from nuscenes.nuscenes import NuScenes
from pyquaternion import Quaternion

from projects.bevscope.models import geometry as geo
from projects.bevscope.synthetic import load_dense_depth, load_instance_mask
from projects.bevscope.synthetic.camera import vignette


def intrinsics(b, h, w, focal=0.8, dtype=torch.float32):
    """(B, 4, 4) pinhole ``cam2img`` with the principal point at the centre."""
    K = torch.eye(4, dtype=dtype).repeat(b, 1, 1)
    K[:, 0, 0] = K[:, 1, 1] = focal * w
    K[:, 0, 2], K[:, 1, 2] = (w - 1) / 2, (h - 1) / 2
    return K


def random_rotvec(n, max_angle, dtype=torch.float64):
    axis = torch.nn.functional.normalize(torch.randn(n, 3, dtype=dtype), dim=1)
    return axis * torch.rand(n, 1, dtype=dtype) * max_angle


def test_disp_depth_round_trip():
    disp = torch.tensor([0.0, 0.25, 1.0])
    scaled, depth = geo.disp_to_depth(disp, 0.1, 80.0)
    assert torch.allclose(depth[[0, 2]], torch.tensor([80.0, 0.1]))
    assert torch.allclose(scaled * depth, torch.ones(3))
    assert torch.allclose(geo.depth_to_disp(depth, 0.1, 80.0), disp, atol=1e-6)


def test_pixel_grid_layout():
    grid = geo.pixel_grid(3, 5, torch.zeros(()))
    assert grid.shape == (3, 15)
    u, v = 4, 2
    assert grid[:, v * 5 + u].tolist() == [4.0, 2.0, 1.0]


def test_backproject_project_returns_pixel_grid():
    torch.manual_seed(0)
    b, h, w = 2, 6, 9
    K = intrinsics(b, h, w)
    depth = torch.rand(b, 1, h, w) * 40 + 1
    points = geo.backproject(depth, geo.inverse(K))
    assert points.shape == (b, 4, h * w)
    v, u = torch.meshgrid(
        torch.arange(h, dtype=torch.float32),
        torch.arange(w, dtype=torch.float32),
        indexing='ij')
    expected = torch.stack([u, v], -1).reshape(1, h * w, 2).expand(b, -1, -1)
    proj = geo.project(points, K, torch.eye(4).expand(b, 4, 4))
    assert torch.allclose(proj['pix'], expected, atol=1e-4)
    assert torch.allclose(proj['depth'], depth.reshape(b, -1))
    # Through a second camera and back, using its pixels and depths only.
    motion = geo.pose_vec_to_mat(
        random_rotvec(b, 0.1).float(),
        torch.randn(b, 3) * 0.2)
    in_b = geo.project(points, K, motion)
    assert (in_b['depth'] > 0).all()
    homog = torch.cat([in_b['pix'], torch.ones(b, h * w, 1)], -1)
    rays = geo.inverse(K)[:, :3, :3] @ homog.transpose(1, 2)
    points_b = torch.cat(
        [rays * in_b['depth'][:, None],
         torch.ones(b, 1, h * w)], 1)
    proj = geo.project(points_b, K, geo.inverse(motion))
    assert torch.allclose(proj['pix'], expected, atol=1e-3)
    assert torch.allclose(proj['depth'], depth.reshape(b, -1), rtol=1e-5)


@pytest.mark.parametrize('dtype', [torch.float64, torch.float32])
def test_axis_angle_round_trip(dtype):
    torch.manual_seed(0)
    vecs = torch.cat([
        random_rotvec(64, math.pi - 1e-3),
        torch.tensor([[0.0, 0, 0], [1e-8, 0, 0], [0, 0, 1e-4],
                      [0, 0, math.pi - 1e-3], [0.0, 2.0, 0]],
                     dtype=torch.float64)
    ]).to(dtype)
    rot = geo.axis_angle_to_matrix(vecs)
    # Independent reference: the matrix exponential of the skew matrix.
    ref = torch.linalg.matrix_exp(geo.skew(vecs.double()))
    tol = 1e-10 if dtype == torch.float64 else 1e-5
    assert torch.allclose(rot.double(), ref, atol=tol)
    assert torch.allclose(geo.matrix_to_axis_angle(rot), vecs, atol=tol * 100)


def test_rotation_gradients_finite_at_identity():
    vec = torch.zeros(2, 3, requires_grad=True)
    out = geo.matrix_to_axis_angle(geo.axis_angle_to_matrix(vec))
    (out * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert torch.isfinite(vec.grad).all()
    assert torch.allclose(vec.grad, torch.tensor([[1.0, 2.0, 3.0]] * 2))


def test_pose_vec_to_mat_and_inverse():
    torch.manual_seed(0)
    vec, trans = random_rotvec(4, 3.0), torch.randn(4, 3, dtype=torch.float64)
    T = geo.pose_vec_to_mat(vec, trans)
    assert torch.allclose(T[:, :3, 3], trans)
    assert torch.allclose(T[:, 3], torch.tensor([0.0, 0, 0, 1]).double())
    T_inv = geo.pose_vec_to_mat(vec, trans, invert=True)
    assert torch.allclose(T_inv @ T, torch.eye(4).double().expand(4, 4, 4))
    back = geo.mat_to_pose_vec(T)
    assert torch.allclose(back.axisangle, vec)
    assert torch.allclose(back.translation, trans)


def test_conjugate_maps_camera_motion_to_ego_motion():
    torch.manual_seed(0)
    ego_motion = geo.pose_vec_to_mat(random_rotvec(3, 0.2), torch.randn(3, 3))
    cam2ego = geo.pose_vec_to_mat(random_rotvec(3, 3.0), torch.randn(3, 3))
    cam_motion = geo.inverse(cam2ego) @ ego_motion @ cam2ego
    assert torch.allclose(geo.conjugate(cam_motion, cam2ego), ego_motion)
    # A point fixed in the world, seen by the camera before and after.
    point_cam = torch.tensor([1.0, -2.0, 7.0, 1.0]).double()
    point_ego = cam2ego[0] @ point_cam
    assert torch.allclose(cam2ego[0] @ cam_motion[0] @ point_cam,
                          ego_motion[0] @ point_ego)


def test_identity_warp_returns_image():
    torch.manual_seed(0)
    b, h, w = 2, 8, 10
    src = torch.rand(b, 3, h, w)
    depth = torch.rand(b, 1, h, w) * 50 + 0.5
    K = intrinsics(b, h, w)
    out = geo.warp(src, depth, K, K, torch.eye(4).expand(b, 4, 4))
    assert out['valid'].all()
    assert torch.allclose(out['img'], src, atol=1e-5)


def test_warp_translation_shifts_by_disparity():
    """x-translation t at depth d moves pixels by focal * t / d."""
    torch.manual_seed(0)
    b, h, w = 1, 6, 20
    src = torch.rand(b, 3, h, w)
    K = intrinsics(b, h, w)
    depth = torch.full((b, 1, h, w), 8.0)
    T = torch.eye(4).repeat(b, 1, 1)
    T[:, 0, 3] = 2 * 8.0 / K[0, 0, 0]  # two pixels to the right
    out = geo.warp(src, depth, K, K, T)
    assert torch.allclose(out['img'][..., :-2], src[..., 2:], atol=1e-5)
    assert out['valid'][..., :-2].all() and not out['valid'][..., -1].any()


PLANE_POINT = torch.tensor([0.0, 0.0, 8.0], dtype=torch.float64)
PLANE_NORMAL = torch.nn.functional.normalize(
    torch.tensor([0.2, -0.3, -1.0], dtype=torch.float64), dim=0)


def texture(points):
    """Smooth world-anchored RGB texture of points (..., 3) on the plane."""
    x, y, z = (points - PLANE_POINT).unbind(-1)
    return torch.stack([
        0.5 + 0.3 * torch.sin(1.7 * x + 0.4 * y),
        0.5 + 0.3 * torch.cos(1.1 * y - 0.9 * z),
        0.5 + 0.2 * torch.sin(0.8 * x + 1.3 * y + 0.5 * z)
    ], 0)


def render_plane(K, world_from_cam, h, w):
    """Analytic image (3, H, W) and depth (1, H, W) of the textured plane.

    The world frame is the target camera frame.
    """
    rays = torch.linalg.inv(K[:3, :3]) @ geo.pixel_grid(h, w, K)
    rot, origin = world_from_cam[:3, :3], world_from_cam[:3, 3]
    dirs = rot @ rays
    depth = ((PLANE_POINT - origin) @ PLANE_NORMAL) / (PLANE_NORMAL @ dirs)
    points = origin[:, None] + dirs * depth
    img = texture(points.T).reshape(3, h, w)
    return img, depth.reshape(1, h, w)


def test_warp_reproduces_rendered_target():
    h, w = 48, 64
    K = intrinsics(1, h, w, dtype=torch.float64)
    src_from_tgt = geo.pose_vec_to_mat(
        torch.tensor([0.02, -0.03, 0.01]).double(),
        torch.tensor([0.3, -0.1, 0.5]).double())
    tgt_img, tgt_depth = render_plane(K[0], torch.eye(4).double(), h, w)
    src_img, _ = render_plane(K[0], geo.inverse(src_from_tgt), h, w)
    assert (tgt_depth > 0).all()

    def error(motion):
        out = geo.warp(src_img[None].float(), tgt_depth[None].float(),
                       K.float(), K.float(), motion[None].float())
        diff = (out['img'][0] - tgt_img.float()).abs().mean(0)
        return diff[out['valid'][0, 0]].mean(), out['valid'].float().mean()

    err, valid_fraction = error(src_from_tgt)
    assert valid_fraction > 0.6
    assert err < 5e-3
    # Same data, wrong direction of the motion: the check can fail.
    assert error(geo.inverse(src_from_tgt))[0] > 10 * err


def test_geometry_keeps_dtype_and_precision_in_bfloat16():
    b, h, w = 1, 4, 640
    K = intrinsics(b, h, w)
    depth = torch.full((b, 1, h, w), 10.0, dtype=torch.bfloat16)
    points = geo.backproject(depth, geo.inverse(K))
    assert points.dtype == torch.bfloat16
    proj = geo.project(points.float(), K, torch.eye(4)[None])
    assert proj['pix'].dtype == torch.float32
    src = torch.rand(b, 3, h, w).bfloat16()
    with torch.autocast('cpu', dtype=torch.bfloat16):
        out = geo.warp(src, depth, K, K, torch.eye(4)[None])
    assert out['img'].dtype == torch.bfloat16
    # bfloat16 pixel coordinates near u = 639 would be off by up to 2 px,
    # which on a random image changes values by ~0.3, not by rounding.
    assert (out['img'].float() - src.float()).abs().max() < 1e-2


def test_warp_reproduces_synthetic_frame(synthetic_root):
    """A rendered sweep warped with true depth and poses matches the next."""
    nusc = NuScenes('v1.0-mini', dataroot=synthetic_root, verbose=False)

    def cam2global(sd):
        mats = []
        for table, key in [('ego_pose', 'ego_pose_token'),
                           ('calibrated_sensor', 'calibrated_sensor_token')]:
            rec = nusc.get(table, sd[key])
            mat = np.eye(4)
            mat[:3, :3] = Quaternion(rec['rotation']).rotation_matrix
            mat[:3, 3] = rec['translation']
            mats.append(mat)
        return torch.from_numpy(mats[0] @ mats[1]).float()

    # The recorded per-frame gains and vignetting divided out: the warp
    # compares radiance, as the photometric loss would after exposure
    # compensation (sensor noise and JPEG remain).
    with open(osp.join(synthetic_root, 'camera_effects.json')) as f:
        effects = json.load(f)

    def image(sd):
        rgb = cv2.imread(osp.join(synthetic_root, sd['filename']))[..., ::-1]
        rgb = rgb.astype(np.float32) / 255.0
        cs = nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
        falloff = vignette(*rgb.shape[:2], np.array(cs['camera_intrinsic']),
                           effects['vignetting'])
        rgb = rgb / (
            falloff[..., None] *
            np.array(effects['gains'][sd['filename']], dtype=np.float32))
        return torch.from_numpy(rgb).permute(2, 0, 1)[None]

    # Side cameras: the ego's forward motion moves their images most.
    for cam in ('CAM_FRONT_LEFT', 'CAM_BACK_LEFT'):
        tgt = nusc.get('sample_data', nusc.sample[1]['data'][cam])
        src = nusc.get('sample_data', tgt['next'])
        cs = nusc.get('calibrated_sensor', tgt['calibrated_sensor_token'])
        K = torch.eye(4)
        K[:3, :3] = torch.tensor(cs['camera_intrinsic'])
        depth = torch.from_numpy(
            load_dense_depth(synthetic_root, tgt['filename']))
        static = torch.from_numpy(
            load_instance_mask(synthetic_root, tgt['filename']) == 0)
        T = torch.linalg.inv(cam2global(src)) @ cam2global(tgt)

        def error(motion):
            out = geo.warp(
                image(src),
                depth.clamp(min=0.1)[None, None], K[None], K[None],
                motion[None])
            mask = out['valid'][0, 0] & static & (depth > 0)
            diff = (out['img'] - image(tgt)).abs().mean(1)[0]
            return diff[mask].mean(), mask.float().mean()

        warped, coverage = error(T)
        unwarped, _ = error(torch.eye(4))
        assert coverage > 0.5
        # JPEG and texture aliasing at 160x90 leave ~0.012 mean abs error.
        assert warped < 0.02
        assert warped < 0.5 * unwarped
        assert warped < 0.5 * error(torch.linalg.inv(T))[0]


def test_warp_sources_equals_one_warp_per_source():
    """Lifting the target once for S sources gives each source's own warp:
    values, validity and the gradients of depth and sources (an explicit
    per-source reference: lift, move, project, sample)."""
    torch.manual_seed(3)
    b, s, c, h, w = 2, 3, 2, 12, 20
    depth = (torch.rand(b, 1, h, w, dtype=torch.float64) * 20 + 1)
    src = torch.rand(b, s, c, h, w, dtype=torch.float64)
    K_tgt = intrinsics(b, h, w, 0.9, torch.float64)
    K_src = torch.stack(
        [intrinsics(b, h, w, 0.7 + 0.1 * k, torch.float64) for k in range(s)],
        1)
    T = torch.eye(4, dtype=torch.float64).repeat(b, s, 1, 1)
    T[..., :3, :3] = geo.axis_angle_to_matrix(random_rotvec(b * s, 0.3)).view(
        b, s, 3, 3)
    T[..., :3, 3] = torch.randn(b, s, 3, dtype=torch.float64)
    depth.requires_grad_(True)
    src.requires_grad_(True)
    out = geo.warp_sources(src, depth, K_tgt, K_src, T)

    v, u = torch.meshgrid(
        torch.arange(h, dtype=torch.float64),
        torch.arange(w, dtype=torch.float64),
        indexing='ij')
    imgs, valids = [], []
    for k in range(s):
        # pixel (u, v) with depth z -> camera point z K^-1 (u, v, 1)
        fx, fy = K_tgt[:, 0, 0, None, None], K_tgt[:, 1, 1, None, None]
        cx, cy = K_tgt[:, 0, 2, None, None], K_tgt[:, 1, 2, None, None]
        z = depth[:, 0]
        pts = torch.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], -1)
        moved = pts @ T[:, k, :3, :3].transpose(1, 2)[:, None] + T[:, k, None,
                                                                   None, :3, 3]
        zs = moved[..., 2]
        us = K_src[:, k, 0, 0, None, None] * moved[..., 0] / zs.clamp(
            min=1e-7) + K_src[:, k, 0, 2, None, None]
        vs = K_src[:, k, 1, 1, None, None] * moved[..., 1] / zs.clamp(
            min=1e-7) + K_src[:, k, 1, 2, None, None]
        grid = torch.stack([(us + 0.5) / w * 2 - 1, (vs + 0.5) / h * 2 - 1],
                           -1)
        imgs.append(
            torch.nn.functional.grid_sample(
                src[:, k], grid, padding_mode='border', align_corners=False))
        valids.append((grid.abs() <= 1).all(-1) & (zs > 0))
    ref_img = torch.stack(imgs, 1)
    ref_valid = torch.stack(valids, 1)[:, :, None]
    assert out['img'].shape == (b, s, c, h, w)
    assert torch.equal(out['valid'], ref_valid)
    assert 0.2 < ref_valid.double().mean() < 0.9  # both cases occur
    torch.testing.assert_close(out['img'], ref_img, rtol=1e-9, atol=1e-9)
    weights = torch.randn_like(ref_img)
    grads = torch.autograd.grad((out['img'] * weights).sum(), (depth, src))
    ref_grads = torch.autograd.grad((ref_img * weights).sum(), (depth, src))
    for got, want in zip(grads, ref_grads):
        torch.testing.assert_close(got, want, rtol=1e-7, atol=1e-9)

    # warp is the one-source case
    one = geo.warp(src[:, 1], depth, K_tgt, K_src[:, 1], T[:, 1])
    torch.testing.assert_close(one['img'], ref_img[:, 1], rtol=1e-9, atol=1e-9)
    assert torch.equal(one['valid'], ref_valid[:, 1])
