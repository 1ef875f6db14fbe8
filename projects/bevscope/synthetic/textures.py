"""Procedural textures, anchored to the world or to the object.

Every colour is a pure function of the surface point's texture coordinates
(global xy for the road, face coordinates of the primitive otherwise), of the
primitive's seed and of the material, so a point has the same albedo in every
camera and frame. Noise octaves finer than about two pixels are faded out
(``footprint`` = metres per pixel), so that the images are not aliased and
photometric consistency between frames holds.
"""
from typing import Dict, Optional, Sequence, Union

import numpy as np

from .world import (BLOCK_PITCH, LANE_WIDTH, MAT_BARRIER, MAT_BLOCK,
                    MAT_BUILDING, MAT_CAR_BODY, MAT_CAR_CABIN, MAT_CONE,
                    MAT_PEDESTRIAN, MAT_POLE, MAT_ROAD, ROAD_HALF_WIDTH)

_MASK = 511
_TABLE = np.random.default_rng(20180801).random((_MASK + 1, _MASK + 1))
FACADES = np.array([[0.72, 0.66, 0.58], [0.62, 0.52, 0.46], [0.80, 0.78, 0.72],
                    [0.55, 0.58, 0.62], [0.70, 0.56, 0.42], [0.50, 0.44, 0.40],
                    [0.78, 0.72, 0.62], [0.60, 0.64, 0.56]])
PAINTS = np.array([[0.75, 0.10, 0.10], [0.10, 0.22, 0.60], [0.88, 0.88, 0.86],
                   [0.08, 0.08, 0.09], [0.62, 0.63, 0.66], [0.20, 0.45, 0.25],
                   [0.85, 0.65, 0.12], [0.40, 0.22, 0.12]])
CLOTHES = np.array([[0.15, 0.20, 0.45], [0.55, 0.12, 0.15], [0.85, 0.85, 0.80],
                    [0.12, 0.12, 0.12], [0.30, 0.50, 0.30], [0.80, 0.55,
                                                             0.20]])
SKIN = np.array([0.80, 0.62, 0.50])
SKY_HORIZON = np.array([0.78, 0.84, 0.90])
SKY_ZENITH = np.array([0.38, 0.56, 0.84])


def hash01(ix: np.ndarray, iy: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Pseudo-random value in [0, 1) of integer lattice points.

    A fixed random table indexed by the lattice point shifted by a
    seed-dependent offset (the pattern repeats every 512 cells).
    """
    seed = np.asarray(seed, np.int64)
    sx = (seed * 40503) >> 3
    sy = (seed * 69069) >> 5
    return _TABLE[(ix.astype(np.int64) + sx) & _MASK,
                  (iy.astype(np.int64) + sy) & _MASK]


def value_noise(u: np.ndarray, v: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Smooth lattice value noise in [0, 1] with unit cell size."""
    fu, fv = np.floor(u), np.floor(v)
    iu, iv = fu.astype(np.int64), fv.astype(np.int64)
    fu, fv = u - fu, v - fv
    su, sv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    seed = np.asarray(seed, np.int64)
    iu = iu + ((seed * 40503) >> 3)
    iv = iv + ((seed * 69069) >> 5)
    i0, i1 = iu & _MASK, (iu + 1) & _MASK
    j0, j1 = iv & _MASK, (iv + 1) & _MASK
    n00, n10 = _TABLE[i0, j0], _TABLE[i1, j0]
    n01, n11 = _TABLE[i0, j1], _TABLE[i1, j1]
    return (n00 + (n10 - n00) * su) * (1 - sv) + (n01 + (n11 - n01) * su) * sv


def fbm(uv: np.ndarray, seed: np.ndarray, freqs: Sequence[float],
        amps: Sequence[float], footprint: np.ndarray) -> np.ndarray:
    """Band-limited sum of noise octaves, zero mean.

    Args:
        uv (np.ndarray): (M, 2) texture coordinates, metres.
        seed (np.ndarray): (M,) or scalar seed.
        freqs (Sequence[float]): octave frequencies, cycles per metre.
        amps (Sequence[float]): octave amplitudes.
        footprint (np.ndarray): (M,) metres per pixel; an octave fades out
            between 4 and 2 pixels per period.

    Returns:
        np.ndarray: (M,) noise, roughly within +-sum(amps)/2.
    """
    out = np.zeros(len(uv))
    for k, (f, a) in enumerate(zip(freqs, amps)):
        w = np.clip(2.0 - 4.0 * f * footprint, 0.0, 1.0)
        if not w.any():
            continue
        n = value_noise(uv[:, 0] * f + 17.0 * k, uv[:, 1] * f - 31.0 * k,
                        seed + 7919 * k)
        out += a * w * (n - 0.5)
    return out


def stripes(coord: np.ndarray, period: Optional[Union[float, np.ndarray]],
            width: Union[float,
                         np.ndarray], footprint: np.ndarray) -> np.ndarray:
    """Anti-aliased coverage of stripes of ``width`` every ``period`` m.

    Stripes are centred on multiples of ``period``; ``period=None`` gives a
    single stripe centred on 0.
    """
    if period is None:
        dist = np.abs(coord)
    else:
        dist = np.abs(coord - period * np.round(coord / period))
    return np.clip((0.5 * width - dist) / np.maximum(footprint, 1e-4) + 0.5,
                   0.0, 1.0)


def _road(uv: np.ndarray, seed: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Asphalt with lane markings and zebra crossings, (M, 3)."""
    x, y = uv[:, 0], uv[:, 1]
    gx = x - BLOCK_PITCH * np.round(x / BLOCK_PITCH)
    gy = y - BLOCK_PITCH * np.round(y / BLOCK_PITCH)
    tone = 0.34 + fbm(uv, seed, (0.08, 0.35, 1.4, 5.6, 22.0),
                      (0.12, 0.22, 0.22, 0.2, 0.14), fp)
    colour = tone[:, None] * np.array([1.0, 0.98, 0.95])
    on_x = np.abs(gy) < ROAD_HALF_WIDTH
    on_y = np.abs(gx) < ROAD_HALF_WIDTH
    white = np.zeros(len(uv))
    yellow = np.zeros(len(uv))
    for lat, along, cross, on in ((gy, x, gx, on_x & ~on_y), (gx, y, gy,
                                                              on_y & ~on_x)):
        alat = np.abs(lat)
        yellow = np.maximum(yellow, on * stripes(alat - 0.12, None, 0.12, fp))
        dash = stripes(along, 9.0, 3.0, fp)
        white = np.maximum(
            white, on * dash * stripes(alat - LANE_WIDTH, None, 0.14, fp))
        white = np.maximum(white,
                           on * stripes(alat - 2 * LANE_WIDTH, None, 0.16, fp))
        zebra = (np.abs(cross) > ROAD_HALF_WIDTH +
                 0.5) & (np.abs(cross) < ROAD_HALF_WIDTH + 3.5) & (
                     alat < 2 * LANE_WIDTH)
        white = np.maximum(white,
                           on * zebra * stripes(lat + 0.3, 1.2, 0.6, fp))
    paint = 0.82 + fbm(uv, seed + 5, (3.0, 12.0), (0.1, 0.08), fp)
    colour = colour * (1 - white[:, None]) + white[:, None] * paint[:, None]
    colour = colour * (1 - yellow[:, None]) + yellow[:, None] * (
        paint[:, None] * np.array([0.95, 0.78, 0.2]))
    return colour


def _tiles(uv: np.ndarray, seed: np.ndarray, fp: np.ndarray,
           size: float) -> np.ndarray:
    """Paving: per-tile tone, grout lines and fine noise, (M,) grey."""
    tone = 0.5 + 0.18 * hash01(
        np.floor(uv[:, 0] / size), np.floor(uv[:, 1] / size), seed)
    # A tile's tone is a step; fade it to the mean where tiles are sub-pixel.
    w = np.clip(2.0 - 4.0 * fp / size, 0.0, 1.0)
    tone = 0.59 * (1 - w) + tone * w
    grout = np.maximum(
        stripes(uv[:, 0], size, 0.03, fp), stripes(uv[:, 1], size, 0.03, fp))
    grout = grout * np.clip(2.0 - 8.0 * fp / size, 0.0, 1.0)
    tone = tone * (1 - 0.45 * grout)
    return tone + fbm(uv, seed, (1.5, 6.0, 24.0), (0.1, 0.1, 0.08), fp)


def _building(surf: Dict[str, np.ndarray], fp: np.ndarray) -> np.ndarray:
    """Facades with window grids; roofs, (M, 3)."""
    uv, seed, face = surf['uv'], surf['seed'], surf['face']
    height = surf['height']
    base = FACADES[seed % len(FACADES)]
    noise = fbm(uv, seed, (0.25, 1.0, 4.0, 16.0), (0.18, 0.2, 0.16, 0.12), fp)
    colour = base * (1 + noise)[:, None]
    floor_h = 3.0 + 0.6 * (seed % 3)
    col_w = 2.4 + 0.5 * (seed % 4)
    wrow = stripes(height - 0.5 * floor_h - 0.2, floor_h, 0.5 * floor_h, fp)
    wcol = stripes(uv[:, 0], col_w, 0.55 * col_w, fp)
    window = wrow * wcol * (height > 1.5)
    glass = (0.14 + 0.16 * hash01(
        np.floor(uv[:, 0] / col_w), np.floor(height / floor_h), seed + 1))
    glass = glass[:, None] * np.array([0.9, 1.0, 1.15])
    colour = colour * (1 - window[:, None]) + glass * window[:, None]
    roof = (0.3 + fbm(uv, seed, (0.5, 2.0, 8.0), (0.15, 0.15, 0.1), fp))
    return np.where((face == 2)[:, None], roof[:, None] * np.ones(3), colour)


def _car(surf: Dict[str, np.ndarray], fp: np.ndarray,
         cabin: np.ndarray) -> np.ndarray:
    """Painted body, glass cabin sides, (M, 3)."""
    uv, seed, face = surf['uv'], surf['seed'], surf['face']
    paint = PAINTS[seed % len(PAINTS)]
    noise = fbm(uv, seed, (0.8, 3.2, 12.8), (0.1, 0.12, 0.1), fp)
    body = paint * (1 + noise)[:, None] + 0.04
    seam = stripes(uv[:, 0], 1.1, 0.04, fp) * (face != 2)
    body = body * (1 - 0.5 * seam[:, None])
    glass = (0.12 + fbm(uv, seed + 3, (2.0, 8.0), (0.12, 0.1), fp))
    glass = glass[:, None] * np.array([0.9, 1.0, 1.1])
    return np.where((cabin & (face != 2))[:, None], glass, body)


def _pedestrian(surf: Dict[str, np.ndarray], fp: np.ndarray) -> np.ndarray:
    """Trousers, shirt and head by height, (M, 3)."""
    seed, height = surf['seed'], surf['height']
    shirt = CLOTHES[seed % len(CLOTHES)]
    legs = CLOTHES[(seed // 7) % len(CLOTHES)]
    colour = np.where((height < 0.85)[:, None], legs, shirt)
    colour = np.where((height > 1.5)[:, None], SKIN, colour)
    noise = fbm(surf['uv'], seed, (2.0, 8.0, 24.0), (0.2, 0.16, 0.1), fp)
    return colour * (1 + noise)[:, None]


def _cone(surf: Dict[str, np.ndarray], fp: np.ndarray) -> np.ndarray:
    """Orange traffic cone with a white reflective band, black base."""
    height = surf['height']
    band = stripes(height - 0.45, None, 0.16, fp)
    colour = (1 - band)[:, None] * np.array([0.95, 0.40, 0.08]) + \
        band[:, None] * np.array([0.92, 0.92, 0.90])
    colour = np.where((height < 0.05)[:, None], 0.08, colour)
    noise = fbm(surf['uv'], surf['seed'], (4.0, 16.0), (0.1, 0.08), fp)
    return colour * (1 + noise)[:, None]


def _barrier(surf: Dict[str, np.ndarray], fp: np.ndarray) -> np.ndarray:
    """Red and white striped plastic, or grey concrete, by seed."""
    uv, seed = surf['uv'], surf['seed']
    stripe = stripes(uv[:, 0] + uv[:, 1], 0.8, 0.4, fp)
    plastic = (1 - stripe)[:, None] * np.array([0.8, 0.12, 0.1]) + \
        stripe[:, None] * np.array([0.9, 0.9, 0.88])
    concrete = (0.62 + fbm(uv, seed, (1.0, 4.0, 16.0),
                           (0.12, 0.1, 0.08), fp))[:, None] * np.ones(3)
    return np.where((seed % 2 == 0)[:, None], plastic, concrete)


def albedo(surf: Dict[str, np.ndarray], footprint: np.ndarray) -> np.ndarray:
    """Albedo of surface points by material.

    Args:
        surf (dict): surface attributes from ``render.surface`` (M points).
        footprint (np.ndarray): (M,) metres per pixel at each point.

    Returns:
        np.ndarray: (M, 3) RGB albedo in [0, 1].
    """
    mat = surf['material']
    out = np.zeros((len(mat), 3))
    groups = {
        MAT_ROAD:
        lambda s, f: _road(s['uv'], s['seed'], f),
        MAT_BLOCK:
        lambda s, f: np.where(
            (s['face'] == 2)[:, None],
            _tiles(s['uv'], s['seed'], f, 0.6)[:, None] * np.array(
                [1.0, 0.97, 0.92]),
            (0.72 + fbm(s['uv'], s['seed'], (2.0, 8.0, 32.0),
                        (0.1, 0.1, 0.06), f))[:, None] * np.ones(3)),
        MAT_BUILDING:
        _building,
        MAT_POLE:
        lambda s, f: (0.45 + fbm(s['uv'], s['seed'], (1.0, 4.0, 16.0), (
            0.15, 0.1, 0.08), f))[:, None] * np.array([0.95, 1.0, 1.05]),
        MAT_CAR_BODY:
        lambda s, f: _car(s, f, np.zeros(len(f), bool)),
        MAT_CAR_CABIN:
        lambda s, f: _car(s, f, np.ones(len(f), bool)),
        MAT_PEDESTRIAN:
        _pedestrian,
        MAT_CONE:
        _cone,
        MAT_BARRIER:
        _barrier,
    }
    for material, fn in groups.items():
        sel = np.nonzero(mat == material)[0]
        if len(sel):
            sub = {k: surf[k][sel] for k in ('uv', 'seed', 'face', 'height')}
            out[sel] = fn(sub, footprint[sel])
    return np.clip(out, 0.0, 1.0)


def sky(dirs: np.ndarray) -> np.ndarray:
    """Sky colour by elevation of the ray, (M, 3) for dirs (M, 3)."""
    up = dirs[:, 2] / np.linalg.norm(dirs, axis=1)
    w = np.clip(up * 2.5, 0.0, 1.0)[:, None]
    return SKY_HORIZON * (1 - w) + SKY_ZENITH * w
