"""Resize/crop geometry, colour jitter and packing of surround frames."""
import numpy as np
import pytest
import torch

from projects.bevscope.datasets.transforms import (PackSurroundInputs,
                                                   SurroundColorJitter,
                                                   SurroundResizeCrop)


def bilinear(img: np.ndarray, u: float, v: float) -> np.ndarray:
    """Bilinear read of an (H, W, C) image, pixel centres at integers."""
    u0, v0 = int(np.floor(u)), int(np.floor(v))
    du, dv = u - u0, v - v0
    top = img[v0, u0] * (1 - du) + img[v0, u0 + 1] * du
    bottom = img[v0 + 1, u0] * (1 - du) + img[v0 + 1, u0 + 1] * du
    return top * (1 - dv) + bottom * dv


def ramp_results(num_cams: int, num_frames: int, height: int,
                 width: int) -> dict:
    """Frames whose channels are the pixel coordinates (u, v, 0)."""
    u, v = np.meshgrid(
        np.arange(width, dtype=np.float32),
        np.arange(height, dtype=np.float32))
    img = np.stack([u, v, np.zeros_like(u)], axis=-1)
    cam2img = np.eye(4)
    cam2img[:3, :3] = [[0.8 * width, 0, width / 2 - 3.3],
                       [0, 0.8 * width, height / 2 + 1.7], [0, 0, 1]]
    lidar2cam = np.eye(4)
    lidar2cam[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    lidar2cam[:3, 3] = [0.1, 0.2, -0.4]
    return dict(
        imgs=[[img.copy() for _ in range(num_frames)]
              for _ in range(num_cams)],
        cam2img=np.tile(cam2img,
                        (num_cams, num_frames, 1, 1)).astype(np.float32),
        lidar2img=np.tile(cam2img @ lidar2cam,
                          (num_cams, 1, 1)).astype(np.float32),
        lidar2cam=lidar2cam,
        img_aug_matrix=np.tile(np.eye(3, dtype=np.float32), (num_cams, 1, 1)),
        img_shape=(height, width),
        ori_shape=(height, width))


def project(mat: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of a 3D point under a 4x4 projection."""
    p = mat @ np.append(point, 1.0)
    return p[:2] / p[2]


@pytest.mark.parametrize('kwargs', [
    dict(keep_ratio=False),
    dict(keep_ratio=True, crop='center'),
    dict(keep_ratio=True, crop='random', scale_range=(1.0, 1.3)),
    dict(keep_ratio=True, crop='bottom', scale_range=(1.2, 1.2)),
])
def test_resize_crop_keeps_projection_on_content(kwargs):
    """A 3D point reads the same original pixel before and after."""
    np.random.seed(0)
    height, width = 90, 160
    results = ramp_results(2, 2, height, width)
    lidar2cam = results['lidar2cam']
    before = {k: results[k].copy() for k in ('cam2img', 'lidar2img')}
    out = SurroundResizeCrop(size=(36, 56), **kwargs)(results)
    assert out['img_shape'] == (36, 56)
    points = np.array([[10.0, 0.5, 0.2], [6.0, -1.0, 0.3], [20, 3.0, 1.0]])
    checked = 0
    for i in range(2):
        for j in range(2):
            assert out['imgs'][i][j].shape == (36, 56, 3)
            for point in points:
                uv0 = project(before['cam2img'][i, j] @ lidar2cam, point)
                uv1 = project(out['cam2img'][i, j] @ lidar2cam, point)
                if not (0 <= uv1[0] < 55 and 0 <= uv1[1] < 35):
                    continue  # cropped away
                checked += 1
                # the ramp image stores each pixel's original coordinates
                read = bilinear(out['imgs'][i][j], *uv1)[:2]
                np.testing.assert_allclose(read, uv0, atol=0.02)
                np.testing.assert_allclose(
                    project(out['lidar2img'][i], point), uv1, atol=1e-3)
                mapped = out['img_aug_matrix'][i] @ np.append(uv0, 1)
                np.testing.assert_allclose(mapped[:2], uv1, atol=1e-3)
        np.testing.assert_allclose(
            project(before['lidar2img'][i], points[0]),
            project(before['cam2img'][i, 0] @ lidar2cam, points[0]),
            atol=1e-3)
    assert checked >= 8


def test_resize_crop_same_per_camera_frames_random_across():
    """A camera's frames share one crop; cameras draw their own."""
    np.random.seed(1)
    results = ramp_results(4, 3, 90, 160)
    out = SurroundResizeCrop(
        size=(40, 64), keep_ratio=True, crop='random', scale_range=(1.0, 1.5))(
            results)
    for i in range(4):
        for j in range(1, 3):
            np.testing.assert_array_equal(out['cam2img'][i, j],
                                          out['cam2img'][i, 0])
    assert len({out['cam2img'][i, 0, 0, 2].round(3) for i in range(4)}) > 1


def test_resize_crop_rejects_bad_arguments():
    with pytest.raises(ValueError, match='scale_range'):
        SurroundResizeCrop(size=(8, 8), keep_ratio=True, scale_range=(0.8, 1))
    with pytest.raises(ValueError, match='crop'):
        SurroundResizeCrop(size=(8, 8), crop='left')


def jitter_results(num_cams: int, num_frames: int) -> dict:
    """Each camera: the same base image, later frames are flips of it."""
    rng = np.random.default_rng(2)
    base = rng.integers(30, 220, size=(12, 20, 3), dtype=np.uint8)
    frames = [base, base[:, ::-1], base[::-1]][:num_frames]
    return dict(imgs=[[f.copy() for f in frames] for _ in range(num_cams)])


def test_colour_jitter_identical_within_camera_differs_across():
    np.random.seed(3)
    out = SurroundColorJitter(prob=1.0)(jitter_results(3, 3))
    for frames in out['imgs']:
        # one colour map per camera: frames are flips of each other before,
        # so they must still be after
        np.testing.assert_array_equal(frames[1], frames[0][:, ::-1])
        np.testing.assert_array_equal(frames[2], frames[0][::-1])
    base = jitter_results(1, 1)['imgs'][0][0]
    assert not np.array_equal(out['imgs'][0][0], base)
    assert not np.array_equal(out['imgs'][0][0], out['imgs'][1][0])
    assert not np.array_equal(out['imgs'][1][0], out['imgs'][2][0])


def test_colour_jitter_disabled_and_identity_factors():
    results = jitter_results(2, 2)
    base = results['imgs'][0][0].copy()
    out = SurroundColorJitter(prob=1.0, enabled=False)(results)
    np.testing.assert_array_equal(out['imgs'][0][0], base)
    out = SurroundColorJitter(
        brightness=0, contrast=0, saturation=0, hue=0, prob=1.0)(
            jitter_results(2, 2))
    np.testing.assert_array_equal(out['imgs'][1][0], base)


def test_colour_jitter_keeps_the_raw_frames_only_when_on():
    """The losses get the un-jittered frames; no copy when jitter is off."""
    np.random.seed(4)
    results = jitter_results(3, 2)
    before = [[f.copy() for f in frames] for frames in results['imgs']]
    out = SurroundColorJitter(prob=1.0)(results)
    for i in range(3):
        for j in range(2):
            np.testing.assert_array_equal(out['imgs_raw'][i][j], before[i][j])
            assert not np.array_equal(out['imgs'][i][j], before[i][j])
    # a camera left alone shares its arrays with imgs_raw (no copy)
    np.random.seed(5)
    out = SurroundColorJitter(prob=0.5)(jitter_results(8, 2))
    same = [out['imgs'][i][0] is out['imgs_raw'][i][0] for i in range(8)]
    assert any(same) and not all(same)
    for transform in (SurroundColorJitter(prob=0.0),
                      SurroundColorJitter(prob=1.0, enabled=False)):
        assert 'imgs_raw' not in transform(jitter_results(2, 2))


def test_colour_jitter_rejects_bad_arguments():
    with pytest.raises(ValueError, match='prob'):
        SurroundColorJitter(prob=1.5)
    with pytest.raises(ValueError, match='hue'):
        SurroundColorJitter(hue=-0.1)
    results = SurroundColorJitter(prob=1.0)(jitter_results(1, 1))
    with pytest.raises(ValueError, match='second colour jitter'):
        SurroundColorJitter(prob=1.0)(results)


def test_pack_raw_frames_beside_the_jittered_ones():
    results = ramp_results(2, 3, 10, 16)
    results['imgs'] = [[img.astype(np.uint8) for img in frames]
                       for frames in results['imgs']]
    np.random.seed(0)
    results = SurroundColorJitter(prob=1.0)(results)
    packed = PackSurroundInputs()(results)['inputs']
    assert packed['imgs_raw'].shape == packed['imgs'].shape
    assert packed['imgs_raw'][1, 2, 0, 3, 7] == 7  # the ramp, un-jittered
    assert not torch.equal(packed['imgs_raw'], packed['imgs'])
    results['imgs_raw'] = [[img[:5] for img in frames]
                           for frames in results['imgs_raw']]
    with pytest.raises(ValueError, match='after the geometric'):
        PackSurroundInputs()(results)


def test_pack_shapes_and_metainfo():
    num_cams, num_frames = 2, 3
    results = ramp_results(num_cams, num_frames, 10, 16)
    results['imgs'] = [[img.astype(np.uint8) for img in frames]
                       for frames in results['imgs']]
    results.update(
        cam_names=['CAM_A', 'CAM_B'],
        frame_ids=[0, -1, 1],
        object_speeds=[1.0, 12.5],
        token='tok',
        gt_depth=[np.zeros((5, 3), np.float32)] * num_cams)
    packed = PackSurroundInputs()(results)
    imgs = packed['inputs']['imgs']
    assert imgs.shape == (num_cams, num_frames, 3, 10, 16)
    assert imgs.dtype == torch.uint8
    # channel 0 is u, channel 1 is v
    assert imgs[1, 2, 0, 3, 7] == 7 and imgs[1, 2, 1, 3, 7] == 3
    assert 'imgs_raw' not in packed['inputs']  # no jitter, no copy
    sample = packed['data_samples']
    assert sample.metainfo['token'] == 'tok'
    assert sample.metainfo['cam2img'].shape == (num_cams, num_frames, 4, 4)
    assert sample.metainfo['object_speeds'].dtype == np.float32
    assert len(sample.gt_depth) == num_cams
