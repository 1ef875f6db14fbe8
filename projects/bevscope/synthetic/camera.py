"""Camera model: exposure, white balance, vignetting and sensor noise.

The renderer gives the same radiance for a static point in every camera and
frame. Real surround rigs expose each camera on its own, so neighbouring
cameras see the same surface with a different gain and colour balance, and
the gain drifts from frame to frame with the auto exposure. This module
turns radiance into the recorded 8-bit image:

    image = quantise(radiance * gain(camera, t) * white_balance(camera)
                     * vignette(u, v) + noise)

- ``gain``: per camera a base exposure drawn log-uniformly in
  ``exposure_range``, times a slow drift ``exp(a * sin(2 pi t / T + phi))``
  (auto exposure; ``a = exposure_drift``, T drawn in 4-12 s): a different
  value at every frame, about 0.5 % apart between 12 Hz frames.
- ``white_balance``: per camera, red and blue gains relative to green drawn
  log-uniformly within ``+-white_balance``.
- ``vignette``: ``1 - vignetting * r^2``, r the distance from the principal
  point over the half diagonal (the corners get ``1 - vignetting``).
- noise: Gaussian, std ``sqrt(shot_noise^2 * x + read_noise^2)`` of full
  scale at signal x (shot noise grows with the signal, read noise not).

All draws are seeded by ``(seed, scene, camera)`` and, for the noise, the
frame, so a dataset is reproducible whatever the number of workers.
"""
from typing import Sequence

import numpy as np

from .sensors import CAMERA_NAMES

DRIFT_PERIOD = (4.0, 12.0)


def camera_gains(seed: int, scene: int, channel: str, t: float,
                 exposure_range: Sequence[float], exposure_drift: float,
                 white_balance: float) -> np.ndarray:
    """RGB gain (exposure times white balance) of one camera frame.

    Args:
        seed (int): dataset seed. scene (int): scene index.
        channel (str): camera name. t (float): world time of the frame, s.
        exposure_range (Sequence[float]): (low, high) base exposure.
        exposure_drift (float): amplitude of the log-gain drift.
        white_balance (float): largest |log| red / blue gain.

    Returns:
        np.ndarray: (3,) float64 gains for R, G, B.
    """
    rng = np.random.default_rng([seed, scene, CAMERA_NAMES.index(channel), 1])
    lo, hi = np.log(exposure_range[0]), np.log(exposure_range[1])
    base = np.exp(rng.uniform(lo, hi))
    red, blue = np.exp(rng.uniform(-white_balance, white_balance, 2))
    period = rng.uniform(*DRIFT_PERIOD)
    phase = rng.uniform(0.0, 2 * np.pi)
    drift = np.exp(exposure_drift * np.sin(2 * np.pi * t / period + phase))
    return base * drift * np.array([red, 1.0, blue])


def vignette(height: int, width: int, cam2img: np.ndarray,
             strength: float) -> np.ndarray:
    """Relative illumination of every pixel, (H, W) in (0, 1].

    Args:
        height, width (int): image size. cam2img (np.ndarray): (3, 3)
            intrinsics (the fall-off is centred on the principal point).
        strength (float): loss of light at the corners, [0, 1).
    """
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    r2 = ((u - cam2img[0, 2])**2 +
          (v - cam2img[1, 2])**2) / (0.25 * (width**2 + height**2))
    return np.clip(1.0 - strength * r2, 0.05, 1.0)


def expose(radiance: np.ndarray, gains: np.ndarray, falloff: np.ndarray,
           read_noise: float, shot_noise: float,
           rng: np.random.Generator) -> np.ndarray:
    """The recorded 8-bit image of a radiance image.

    Args:
        radiance (np.ndarray): (H, W, 3) linear colour, [0, 1] nominal.
        gains (np.ndarray): (3,) from :func:`camera_gains`.
        falloff (np.ndarray): (H, W) from :func:`vignette`.
        read_noise (float): std of the signal-independent noise, full scale.
        shot_noise (float): std of the signal-dependent noise at full scale.
        rng (np.random.Generator): the frame's noise generator.

    Returns:
        np.ndarray: (H, W, 3) uint8 RGB.
    """
    signal = radiance * gains * falloff[..., None]
    if read_noise > 0 or shot_noise > 0:
        std = np.sqrt(shot_noise**2 * np.maximum(signal, 0.0) + read_noise**2)
        signal = signal + std * rng.standard_normal(signal.shape)
    return np.round(np.clip(signal, 0.0, 1.0) * 255).astype(np.uint8)
