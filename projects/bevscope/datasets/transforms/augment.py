"""Geometric and photometric augmentation of surround frames."""
from typing import Sequence, Tuple

import cv2
import mmcv
import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS

# ITU-R BT.601 luma and the YIQ colour space (hue rotates I/Q about Y)
LUMA = np.array([0.299, 0.587, 0.114])
RGB2YIQ = np.array([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322],
                    [0.211, -0.523, 0.312]])


def resize_crop_matrix(scale: Tuple[float, float],
                       offset: Tuple[int, int]) -> np.ndarray:
    """Pixel map of a resize followed by a crop, pixel centres at integers.

    ``cv2.resize`` samples output pixel ``u'`` at input ``(u' + 0.5) / s -
    0.5``, so an input pixel ``u`` lands at ``s * u + 0.5 * (s - 1)``; the
    crop then subtracts its offset.

    Args:
        scale (tuple[float, float]): (sx, sy) = new size / old size.
        offset (tuple[int, int]): (x0, y0) top-left corner of the crop in
            the resized image.

    Returns:
        np.ndarray: (3, 3) float64 map of homogeneous pixels ``(u, v, 1)``.
    """
    sx, sy = scale
    return np.array([[sx, 0, 0.5 * (sx - 1) - offset[0]],
                     [0, sy, 0.5 * (sy - 1) - offset[1]], [0, 0, 1]])


@TRANSFORMS.register_module()
class SurroundResizeCrop(BaseTransform):
    """Resize and crop every frame to the network input size.

    One scale and crop is drawn per camera and applied to all its frames;
    ``cam2img`` (every frame), ``lidar2img`` and ``img_aug_matrix`` are
    updated with the same pixel map (see :func:`resize_crop_matrix`), so a
    3D point projects onto the same image content before and after.

    With ``keep_ratio=False`` the image is resized to ``size`` exactly (the
    aspect ratio changes, nothing is cropped: SurroundDepth's 900x1600 ->
    352x640). With ``keep_ratio=True`` it is scaled by ``max(H/H0, W/W0)``
    times a factor drawn from ``scale_range`` and cropped to ``size``.

    Required Keys: imgs, cam2img, lidar2img, img_aug_matrix, img_shape

    Optional Keys: swap_lidar2img (a partner sample's, lifted as
    ``lidar2img``)

    Modified Keys: imgs, cam2img, lidar2img, img_aug_matrix, img_shape,
    swap_lidar2img

    Args:
        size (Sequence[int]): Output (H, W).
        keep_ratio (bool): Keep the aspect ratio and crop. Defaults to
            False.
        scale_range (Sequence[float]): Range of the extra scale factor (>=
            1) when ``keep_ratio``. Defaults to (1.0, 1.0).
        crop (str): ``'center'``, ``'bottom'`` (keep the lower part, where
            the road is) or ``'random'`` when ``keep_ratio``. Defaults to
            'center'.
        interpolation (str): mmcv interpolation. Defaults to 'bilinear'.
    """

    CROPS = ('center', 'bottom', 'random')

    def __init__(self,
                 size: Sequence[int],
                 keep_ratio: bool = False,
                 scale_range: Sequence[float] = (1.0, 1.0),
                 crop: str = 'center',
                 interpolation: str = 'bilinear') -> None:
        if len(size) != 2 or min(size) <= 0:
            raise ValueError(f'size must be (H, W) > 0, got {size}')
        if not 1.0 <= scale_range[0] <= scale_range[1]:
            raise ValueError(f'scale_range must satisfy 1 <= low <= high '
                             f'(a crop cannot be larger than the image), got '
                             f'{scale_range}')
        if crop not in self.CROPS:
            raise ValueError(f'crop must be one of {self.CROPS}, got {crop}')
        self.size = (int(size[0]), int(size[1]))
        self.keep_ratio = keep_ratio
        self.scale_range = tuple(scale_range)
        self.crop = crop
        self.interpolation = interpolation

    def _sample(self, height: int,
                width: int) -> Tuple[Tuple[int, int], Tuple[int, int]]:
        """Draw the resized (W', H') and the crop offset (x0, y0)."""
        out_h, out_w = self.size
        if not self.keep_ratio:
            return (out_w, out_h), (0, 0)
        scale = max(out_h / height,
                    out_w / width) * np.random.uniform(*self.scale_range)
        new_w, new_h = round(width * scale), round(height * scale)
        new_w, new_h = max(new_w, out_w), max(new_h, out_h)
        free_x, free_y = new_w - out_w, new_h - out_h
        if self.crop == 'random':
            offset = (np.random.randint(free_x + 1),
                      np.random.randint(free_y + 1))
        elif self.crop == 'bottom':
            offset = (free_x // 2, free_y)
        else:
            offset = (free_x // 2, free_y // 2)
        return (new_w, new_h), offset

    def transform(self, results: dict) -> dict:
        """Resize and crop; see the class docstring for the keys."""
        out_h, out_w = self.size
        cam2img = results['cam2img'].astype(np.float64)
        to_img = {
            k: results[k].astype(np.float64)
            for k in ('lidar2img', 'swap_lidar2img') if k in results
        }
        aug = results['img_aug_matrix'].astype(np.float64)
        for i, frames in enumerate(results['imgs']):
            height, width = frames[0].shape[:2]
            (new_w, new_h), (x0, y0) = self._sample(height, width)
            frames[:] = [
                mmcv.imresize(
                    img, (new_w, new_h),
                    interpolation=self.interpolation)[y0:y0 + out_h,
                                                      x0:x0 + out_w]
                for img in frames
            ]
            pix = resize_crop_matrix((new_w / width, new_h / height), (x0, y0))
            lift = np.eye(4)
            lift[:3, :3] = pix
            cam2img[i] = lift @ cam2img[i]
            for mats in to_img.values():
                mats[i] = lift @ mats[i]
            aug[i] = pix @ aug[i]
        results.update({k: v.astype(np.float32) for k, v in to_img.items()})
        results.update(
            cam2img=cam2img.astype(np.float32),
            img_aug_matrix=aug.astype(np.float32),
            img_shape=self.size)
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(size={self.size}, keep_ratio='
                f'{self.keep_ratio}, scale_range={self.scale_range}, crop='
                f'{self.crop}, interpolation={self.interpolation})')


def colour_matrix(brightness: float, contrast: float, saturation: float,
                  hue: float,
                  mean_luma: float) -> Tuple[np.ndarray, np.ndarray]:
    """Affine RGB map ``x -> A @ x + b`` of a colour jitter.

    Brightness, contrast (about ``mean_luma`` after brightness), saturation
    (about the pixel's luma) and hue (a rotation of the YIQ chroma plane, an
    approximation of an HSV hue shift) compose, in this order, to one affine
    map; clipping happens once, after it.

    Args:
        brightness (float): Brightness factor (1: unchanged).
        contrast (float): Contrast factor (1: unchanged).
        saturation (float): Saturation factor (1: unchanged).
        hue (float): Hue shift as a fraction of a full turn.
        mean_luma (float): Mean luma of the reference image (0..255).

    Returns:
        tuple[np.ndarray, np.ndarray]: A (3, 3) and b (3,).
    """
    eye = np.eye(3)
    mat = brightness * eye
    mat = contrast * mat
    offset = (1 - contrast) * brightness * mean_luma * np.ones(3)
    sat = saturation * eye + (1 - saturation) * np.outer(np.ones(3), LUMA)
    angle = 2 * np.pi * hue
    rot = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)],
                    [0, np.sin(angle), np.cos(angle)]])
    hue_mat = np.linalg.inv(RGB2YIQ) @ rot @ RGB2YIQ
    post = hue_mat @ sat
    return post @ mat, post @ offset


@TRANSFORMS.register_module()
class SurroundColorJitter(BaseTransform):
    """Colour jitter drawn per camera, identical across its frames.

    The networks see the jittered frames; the photometric losses must not
    (docs/design.md "Losses"): the jitter is drawn independently per camera,
    like real exposure differences, so a cross-camera comparison of jittered
    images would compare differently coloured pictures. The un-jittered frames
    are therefore kept as ``imgs_raw`` (packed by
    ``PackSurroundInputs``, used by the losses), only while the transform
    is on (``enabled`` and ``prob > 0``). They share the arrays of the
    cameras that are not jittered, so no image is copied here. All frames
    of one camera get exactly the same colour map (its contrast reference
    is the target frame's mean luma). Put it after the geometric
    transforms: ``imgs_raw`` must show the same pixels as ``imgs``.

    Required Keys: imgs (N lists of T (H, W, 3) RGB images; uint8 ones are
    rounded and saturated)

    Modified Keys: imgs

    Added Keys: imgs_raw (N lists of T images, the un-jittered ``imgs``;
    only while the transform is on)

    Args:
        brightness (float): Factor drawn from [1 - b, 1 + b]. Defaults to
            0.2.
        contrast (float): Factor drawn from [1 - c, 1 + c]. Defaults to 0.2.
        saturation (float): Factor drawn from [1 - s, 1 + s]. Defaults to
            0.2.
        hue (float): Shift drawn from [-h, h] turns. Defaults to 0.05.
        prob (float): Probability that a camera is jittered. Defaults to
            0.5 (Monodepth2).
        enabled (bool): False turns the transform into the identity, for a
            config switch. Defaults to True.
    """

    def __init__(self,
                 brightness: float = 0.2,
                 contrast: float = 0.2,
                 saturation: float = 0.2,
                 hue: float = 0.05,
                 prob: float = 0.5,
                 enabled: bool = True) -> None:
        if not 0 <= prob <= 1:
            raise ValueError(f'SurroundColorJitter: prob must lie in [0, 1], '
                             f'got {prob}')
        spreads = dict(
            brightness=brightness,
            contrast=contrast,
            saturation=saturation,
            hue=hue)
        negative = {k: v for k, v in spreads.items() if v < 0}
        if negative:
            raise ValueError(f'SurroundColorJitter: spreads must be >= 0, got '
                             f'{negative}')
        self.brightness = brightness
        self.contrast = contrast
        self.saturation = saturation
        self.hue = hue
        self.prob = prob
        self.enabled = enabled

    def _draw(self, mean_luma: float) -> Tuple[np.ndarray, np.ndarray]:
        """Draw one camera's colour map."""

        def factor(spread: float) -> float:
            return np.random.uniform(1 - spread, 1 + spread)

        return colour_matrix(
            factor(self.brightness), factor(self.contrast),
            factor(self.saturation), np.random.uniform(-self.hue, self.hue),
            mean_luma)

    def transform(self, results: dict) -> dict:
        """Jitter the colours; see the class docstring for the keys."""
        if not self.enabled or self.prob <= 0:
            return results
        if 'imgs_raw' in results:
            raise ValueError('SurroundColorJitter: the results already hold '
                             'imgs_raw (a second colour jitter in the '
                             'pipeline?)')
        # the frames are replaced, not modified: the originals stay intact
        results['imgs_raw'] = [list(frames) for frames in results['imgs']]
        for frames in results['imgs']:
            if np.random.rand() >= self.prob:
                continue
            mean_luma = float(np.asarray(cv2.mean(frames[0])[:3]) @ LUMA)
            mat, offset = self._draw(mean_luma)
            # (3, 4) affine per pixel; cv2 rounds and saturates uint8
            affine = np.concatenate([mat, offset[:, None]], axis=1)
            frames[:] = [cv2.transform(img, affine) for img in frames]
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(brightness={self.brightness}, '
                f'contrast={self.contrast}, saturation={self.saturation}, '
                f'hue={self.hue}, prob={self.prob}, enabled={self.enabled})')
