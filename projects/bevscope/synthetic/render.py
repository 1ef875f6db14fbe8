"""Vectorised ray casting of the synthetic world for cameras and LiDAR.

Rays are intersected analytically with the ground (road at ``z = 0``,
kerbed sidewalk blocks), oriented boxes and vertical cylinders
(:class:`~.world.Primitives`). Each primitive is tested only against the
rays of a window (a pixel rectangle for a camera, a set of azimuth columns
for the LiDAR) that can reach it, front to back, so a frame costs a few tens
of milliseconds. Surfaces are textured procedurally in world (or
object) coordinates by ``textures.py`` and shaded Lambertian under a fixed
sun with cast shadows, so a static point looks the same from every camera
and frame (the camera model of ``camera.py`` then makes the cameras
differ). Rays that hit
nothing within ``max_range`` see the sky: no depth.

Depth is the camera z coordinate (as nuScenes' projected LiDAR depth).

Matrix products are written with ``np.einsum`` rather than ``@``: BLAS
threads would oversubscribe the render processes.
"""
from typing import Dict, List, Optional, Tuple, Union

import numpy as np

from .textures import albedo, sky
from .world import (BLOCK_PITCH, KERB_HEIGHT, MAT_BLOCK, MAT_ROAD,
                    ROAD_HALF_WIDTH, Primitives)

Window = Tuple[Union[slice, np.ndarray], Union[slice, np.ndarray]]
SUN = np.array([0.45, 0.28, 0.85]) / np.linalg.norm([0.45, 0.28, 0.85])
AMBIENT = 0.42
NEAR = 0.05
# Velodyne HDL-32E as on nuScenes' LIDAR_TOP: 32 beams, +10.67 to -30.67 deg.
LIDAR_ELEVATIONS = np.deg2rad(np.linspace(-30.67, 10.67, 32))
LIDAR_AZIMUTH_STEPS = 1084
LIDAR_MAX_RANGE = 80.0
CAMERA_MAX_RANGE = 250.0
KIND_SKY, KIND_ROAD, KIND_BOX, KIND_CYL, KIND_TOP, KIND_KERB = range(6)


def rotz(yaw: np.ndarray) -> np.ndarray:
    """Rotation matrices about z, shape ``yaw.shape + (3, 3)``."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([
        np.stack([c, -s, z], -1),
        np.stack([s, c, z], -1),
        np.stack([z, z, o], -1)
    ], -2)


def box_corners(centre: np.ndarray, half: np.ndarray,
                yaw: np.ndarray) -> np.ndarray:
    """Corners of oriented boxes.

    Args:
        centre (np.ndarray): (K, 3). half (np.ndarray): (K, 3) half sizes
            along the box's own axes. yaw (np.ndarray): (K,).

    Returns:
        np.ndarray: (K, 8, 3) corners in the global frame.
    """
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                      for sz in (-1, 1)],
                     dtype=np.float64)
    local = signs[None] * half[:, None]
    return centre[:, None] + np.einsum('kij,knj->kni', rotz(yaw), local)


def primitive_corners(prims: Primitives) -> np.ndarray:
    """Bounding-box corners of all boxes then all cylinders, (K + C, 8, 3)."""
    cyl_centre = np.concatenate(
        [prims.cyl_centre,
         prims.cyl_z.mean(1, keepdims=True)], 1)
    cyl_half = np.stack([
        prims.cyl_radius, prims.cyl_radius, 0.5 *
        (prims.cyl_z[:, 1] - prims.cyl_z[:, 0])
    ], 1)
    return np.concatenate([
        box_corners(prims.box_centre, prims.box_half, prims.box_yaw),
        box_corners(cyl_centre, cyl_half, np.zeros(prims.num_cylinders))
    ])


def _box_t(origin: np.ndarray, d: np.ndarray, centre: np.ndarray,
           half: np.ndarray, yaw: float) -> np.ndarray:
    """Ray parameter of the first hit of an oriented box (inf: no hit).

    Args:
        origin (np.ndarray): (3,) ray origin. d (np.ndarray): (3, ...) ray
            directions, component first.
        centre, half (np.ndarray): (3,). yaw (float): box heading.

    Returns:
        np.ndarray: (...,) ray parameter ``t`` (point = origin + t * dir).
    """
    o = origin - centre
    if yaw == 0.0:
        ox, oy, dx, dy = o[0], o[1], d[0], d[1]
    else:
        c, s = np.cos(yaw), np.sin(yaw)
        ox, oy = c * o[0] + s * o[1], c * o[1] - s * o[0]
        dx, dy = c * d[0] + s * d[1], c * d[1] - s * d[0]
    t_lo, t_hi = None, None
    with np.errstate(divide='ignore', invalid='ignore'):
        for o_, d_, h_ in ((ox, dx, half[0]), (oy, dy, half[1]), (o[2], d[2],
                                                                  half[2])):
            inv = 1.0 / d_
            ta = (-h_ - o_) * inv
            tb = (h_ - o_) * inv
            lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
            t_lo = lo if t_lo is None else np.maximum(t_lo, lo)
            t_hi = hi if t_hi is None else np.minimum(t_hi, hi)
    return np.where((t_lo <= t_hi) & (t_lo > NEAR), t_lo, np.inf)


def _cylinder_t(origin: np.ndarray, d: np.ndarray, centre: np.ndarray,
                z: np.ndarray, radius: float) -> np.ndarray:
    """Ray parameter of the first hit of a vertical capped cylinder.

    Args:
        origin (np.ndarray): (3,). d (np.ndarray): (3, ...) directions.
        centre (np.ndarray): (2,) axis xy. z (np.ndarray): (2,) bottom, top.
        radius (float): radius.

    Returns:
        np.ndarray: (...,) ray parameter, inf where there is no hit.
    """
    ox, oy = origin[0] - centre[0], origin[1] - centre[1]
    dx, dy, dz = d[0], d[1], d[2]
    a = dx * dx + dy * dy
    b = 2.0 * (ox * dx + oy * dy)
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(divide='ignore', invalid='ignore'):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
        zs = origin[2] + t_side * dz
        ok = (disc >= 0) & (t_side > NEAR) & (zs >= z[0]) & (zs <= z[1])
        t = np.where(ok, t_side, np.inf)
        if origin[2] > z[1]:
            t_cap = (z[1] - origin[2]) / dz
            px, py = ox + t_cap * dx, oy + t_cap * dy
            cap = (dz < 0) & (px * px + py * py <= radius * radius) & (
                t_cap > NEAR)
            t = np.minimum(t, np.where(cap, t_cap, np.inf))
    return t


def on_road(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Whether global points lie on the road grid (not on a block)."""
    gx = x - BLOCK_PITCH * np.round(x / BLOCK_PITCH)
    gy = y - BLOCK_PITCH * np.round(y / BLOCK_PITCH)
    return (np.abs(gx) < ROAD_HALF_WIDTH) | (np.abs(gy) < ROAD_HALF_WIDTH)


def cast_ground(origin: np.ndarray, d: np.ndarray,
                max_range: float) -> Dict[str, np.ndarray]:
    """Intersect rays with the ground height field: road and kerbed blocks.

    The road is ``z = 0``; every block between roads is a sidewalk slab of
    ``KERB_HEIGHT`` whose side faces are the kerbs. A ray meets a slab top,
    else a kerb face when it comes down inside a block, else the road.
    (A ray grazing over a whole block and back to the road, below 0.2 deg
    of elevation, is taken to hit the road.)

    Args:
        origin (np.ndarray): (3,) above the slabs. d (np.ndarray): (3, M).
        max_range (float): farther hits are dropped.

    Returns:
        dict: ``t`` (M,), ``kind`` (M,) (0 none, KIND_ROAD, KIND_TOP,
        KIND_KERB), ``index`` (M,) kerb normal code 0..3 (+x, -x, +y, -y).
    """
    if origin[2] <= KERB_HEIGHT:
        raise ValueError(f'sensor origin {origin} below the kerb height')
    m = d.shape[1]
    down = d[2] < -1e-9
    with np.errstate(divide='ignore', invalid='ignore'):
        t_top = np.where(down, (KERB_HEIGHT - origin[2]) / d[2], np.inf)
        t_road = np.where(down, -origin[2] / d[2], np.inf)
    t = np.full(m, np.inf)
    kind = np.zeros(m, np.int8)
    index = np.zeros(m, np.int64)
    x1, y1 = origin[0] + t_top * d[0], origin[1] + t_top * d[1]
    x0, y0 = origin[0] + t_road * d[0], origin[1] + t_road * d[1]
    with np.errstate(invalid='ignore'):
        road1, road0 = on_road(x1, y1), on_road(x0, y0)
    top = down & ~road1
    t[top], kind[top] = t_top[top], KIND_TOP
    road = down & road1 & road0
    t[road], kind[road] = t_road[road], KIND_ROAD
    sel = np.nonzero(down & road1 & ~road0)[0]
    if len(sel):
        # Enter the block under the road hit through its xy box.
        entry, code = np.full(len(sel), -np.inf), np.zeros(len(sel), int)
        for axis, p in ((0, x0[sel]), (1, y0[sel])):
            cell = BLOCK_PITCH * np.floor(p / BLOCK_PITCH)
            lo, hi = cell + ROAD_HALF_WIDTH, cell + BLOCK_PITCH - (
                ROAD_HALF_WIDTH)
            dd = d[axis, sel]
            with np.errstate(divide='ignore', invalid='ignore'):
                ta = (lo - origin[axis]) / dd
                tb = (hi - origin[axis]) / dd
            t_in = np.minimum(ta, tb)
            better = t_in > entry
            entry = np.where(better, t_in, entry)
            # Face normal points out of the block, against the ray.
            code = np.where(better, 2 * axis + (dd > 0), code)
        t[sel] = np.clip(entry, t_top[sel], t_road[sel])
        kind[sel], index[sel] = KIND_KERB, code
    far = t > max_range
    t[far], kind[far] = np.inf, 0
    return dict(t=t, kind=kind, index=index)


def cast(
    prims: Primitives,
    origin: np.ndarray,
    dirs: np.ndarray,
    windows: List[Optional[Window]],
    max_range: float,
    own_masks: Optional[Dict[int,
                             np.ndarray]] = None) -> Dict[str, np.ndarray]:
    """Find the first surface along every ray.

    Primitives are visited front to back; one whose bounding sphere lies
    behind the surfaces already found in its window is skipped.

    Args:
        prims (Primitives): the scene at the rays' instant.
        origin (np.ndarray): (3,) common ray origin, global frame.
        dirs (np.ndarray): (R, S, 3) ray directions, global frame (need not
            be unit).
        windows (list): per primitive (boxes then cylinders) the
            ``(rows, cols)`` index of the rays that may hit it, or None.
        max_range (float): ray parameter beyond which nothing is hit.
        own_masks (dict, optional): if given, filled with ``instance ->
            (R, S) bool`` rays hitting that instance ignoring occlusion.

    Returns:
        dict: ``t`` (R, S) ray parameter (inf: sky), ``kind`` (R, S) int8
        (KIND_*), ``index`` (R, S) primitive index within its kind (kerb
        normal code for kerbs).
    """
    shape = dirs.shape[:2]
    comp = np.ascontiguousarray(np.moveaxis(dirs, -1, 0))
    ground = cast_ground(origin, comp.reshape(3, -1), max_range)
    best = ground['t'].reshape(shape)
    kind = ground['kind'].reshape(shape)
    index = ground['index'].reshape(shape)
    nb = prims.num_boxes
    corners = primitive_corners(prims)
    centre = corners.mean(1)
    radius = np.linalg.norm(corners[:, 0] - corners[:, 7], axis=1) / 2
    norm_max = np.sqrt((comp**2).sum(0).max())
    near = (np.linalg.norm(centre - origin, axis=1) - radius) / norm_max
    instance = np.concatenate([prims.box_instance, prims.cyl_instance])
    for k in np.argsort(near, kind='stable'):
        window = windows[k]
        if window is None:
            continue
        rows, cols = window
        sub_best = best[rows, cols]
        if sub_best.size == 0:
            continue
        own = own_masks is not None and instance[k] > 0
        live = sub_best > near[k]
        if not own and not live.any():
            continue
        d = comp[:, rows, cols]
        if not own and live.mean() < 0.5:
            d = d[:, live]
        if k < nb:
            t = _box_t(origin, d, prims.box_centre[k], prims.box_half[k],
                       prims.box_yaw[k])
        else:
            j = k - nb
            t = _cylinder_t(origin, d, prims.cyl_centre[j], prims.cyl_z[j],
                            prims.cyl_radius[j])
        t = np.where(t <= max_range, t, np.inf)
        if t.shape != sub_best.shape:
            full = np.full(sub_best.shape, np.inf)
            full[live] = t
            t = full
        if own:
            mask = own_masks.setdefault(
                int(instance[k]), np.zeros(shape, bool))
            mask[rows, cols] |= np.isfinite(t)
        closer = t < sub_best
        if not closer.any():
            continue
        best[rows, cols] = np.where(closer, t, sub_best)
        kind[rows, cols] = np.where(closer, KIND_BOX if k < nb else KIND_CYL,
                                    kind[rows, cols])
        index[rows, cols] = np.where(closer, k if k < nb else k - nb,
                                     index[rows, cols])
    return dict(t=best, kind=kind, index=index)


def surface(prims: Primitives, origin: np.ndarray, dirs: np.ndarray,
            hits: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    """Surface attributes at the hits of the rays that hit something.

    Args:
        prims (Primitives): the scene. origin (np.ndarray): (3,).
        dirs (np.ndarray): (M, 3) directions of the hitting rays.
        hits (dict): ``t``, ``kind``, ``index`` of those rays, each (M,).

    Returns:
        dict: ``point`` (M, 3) global, ``normal`` (M, 3) global unit,
        ``material`` (M,), ``seed`` (M,), ``instance`` (M,), ``uv`` (M, 2)
        texture coordinates on the face (metres), ``height`` (M,) height
        above the primitive's base, ``face`` (M,) 0/1 side, 2 top.
    """
    t, kind, index = hits['t'], hits['kind'], hits['index']
    m = len(t)
    point = origin + t[:, None] * dirs
    out = dict(
        point=point,
        normal=np.tile([0.0, 0.0, 1.0], (m, 1)),
        material=np.full(m, MAT_ROAD, np.int64),
        seed=np.full(m, prims.ground_seed, np.int64),
        instance=np.zeros(m, np.int64),
        uv=point[:, :2].copy(),
        height=point[:, 2].copy(),
        face=np.full(m, 2, np.int64))
    out['material'][(kind == KIND_TOP) | (kind == KIND_KERB)] = MAT_BLOCK
    sel = np.nonzero(kind == KIND_KERB)[0]
    if len(sel):
        code = index[sel]
        axis = code // 2
        normal = np.zeros((len(sel), 3))
        normal[np.arange(len(sel)), axis] = np.where(code % 2 == 0, 1.0, -1.0)
        out['normal'][sel] = normal
        out['uv'][sel] = np.stack(
            [np.where(axis == 0, point[sel, 1], point[sel, 0]), point[sel, 2]],
            1)
        out['face'][sel] = 0
    sel = np.nonzero(kind == KIND_BOX)[0]
    if len(sel):
        k = index[sel]
        rot = rotz(prims.box_yaw[k])
        local = np.einsum('mji,mj->mi', rot, point[sel] - prims.box_centre[k])
        half = prims.box_half[k]
        axis = np.argmax(np.abs(local) / half, axis=1)
        sign = np.sign(local[np.arange(len(sel)), axis])
        n_local = np.zeros((len(sel), 3))
        n_local[np.arange(len(sel)), axis] = sign
        out['normal'][sel] = np.einsum('mij,mj->mi', rot, n_local)
        uv = np.where((axis == 0)[:, None], local[:, [1, 2]],
                      np.where((axis == 1)[:, None], local[:, [0, 2]],
                               local[:, [0, 1]]))
        out['uv'][sel] = uv
        out['height'][sel] = local[:, 2] + half[:, 2]
        out['face'][sel] = np.where(axis == 2, 2, axis)
        out['material'][sel] = prims.box_material[k]
        out['seed'][sel] = prims.box_seed[k]
        out['instance'][sel] = prims.box_instance[k]
    sel = np.nonzero(kind == KIND_CYL)[0]
    if len(sel):
        j = index[sel]
        rel = point[sel, :2] - prims.cyl_centre[j]
        r = prims.cyl_radius[j]
        top = prims.cyl_z[j, 1]
        cap = (np.abs(point[sel, 2] - top) < 1e-6) & (
            np.linalg.norm(rel, axis=1) < r * (1 - 1e-6))
        radial = rel / np.maximum(np.linalg.norm(rel, axis=1), 1e-9)[:, None]
        out['normal'][sel] = np.where(
            cap[:, None], [0.0, 0.0, 1.0],
            np.concatenate([radial, np.zeros((len(sel), 1))], 1))
        angle = np.arctan2(rel[:, 1], rel[:, 0]) - prims.cyl_yaw[j]
        angle = np.mod(angle + np.pi, 2 * np.pi) - np.pi
        height = point[sel, 2] - prims.cyl_z[j, 0]
        out['uv'][sel] = np.where(cap[:, None], rel,
                                  np.stack([angle * r, height], 1))
        out['height'][sel] = height
        out['face'][sel] = np.where(cap, 2, 0)
        out['material'][sel] = prims.cyl_material[j]
        out['seed'][sel] = prims.cyl_seed[j]
        out['instance'][sel] = prims.cyl_instance[j]
    return out


def camera_windows(prims: Primitives, origin: np.ndarray,
                   world_from_cam: np.ndarray, cam2img: np.ndarray,
                   height: int, width: int,
                   max_range: float) -> List[Optional[Window]]:
    """Pixel rectangle of each primitive's projected bounding box.

    Args:
        prims (Primitives): the scene. origin (np.ndarray): (3,) camera
            centre. world_from_cam (np.ndarray): (3, 3) rotation camera ->
            global. cam2img (np.ndarray): (3, 3) intrinsics.
        height, width (int): image size. max_range (float): culling range.

    Returns:
        list: per primitive ``(row slice, col slice)`` or None (culled).
    """
    corners = primitive_corners(prims)
    cam = np.einsum('knj,ji->kni', corners - origin, world_from_cam)
    z = cam[..., 2]
    dist = np.linalg.norm(corners.mean(1) - origin, axis=1)
    radius = np.linalg.norm(corners[:, 0] - corners[:, 7], axis=1) / 2
    zc = np.maximum(z, NEAR)
    u = cam2img[0, 0] * cam[..., 0] / zc + cam2img[0, 2]
    v = cam2img[1, 1] * cam[..., 1] / zc + cam2img[1, 2]
    culled = (z.max(1) <= NEAR) | (dist - radius > max_range)
    whole = z.min(1) <= NEAR
    c0 = np.clip(np.floor(u.min(1)), 0, width).astype(int)
    c1 = np.clip(np.ceil(u.max(1)) + 1, 0, width).astype(int)
    r0 = np.clip(np.floor(v.min(1)), 0, height).astype(int)
    r1 = np.clip(np.ceil(v.max(1)) + 1, 0, height).astype(int)
    c0[whole], r0[whole], c1[whole], r1[whole] = 0, 0, width, height
    culled |= (c0 >= c1) | (r0 >= r1)
    return [
        None if cull else (slice(a, b), slice(c, d))
        for cull, a, b, c, d in zip(culled.tolist(), r0.tolist(), r1.tolist(),
                                    c0.tolist(), c1.tolist())
    ]


def _sun_basis() -> np.ndarray:
    """(3, 3) rows: two unit vectors across the sun direction, then it."""
    a = np.cross(SUN, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(SUN, a), SUN])


def _box_blocks(origin: np.ndarray, d: np.ndarray, centre: np.ndarray,
                half: np.ndarray, yaw: float) -> np.ndarray:
    """Whether rays from many origins along one direction meet a box.

    Args:
        origin (np.ndarray): (M, 3) ray origins. d (np.ndarray): (3,) unit
            direction. centre, half (np.ndarray): (3,). yaw (float).

    Returns:
        np.ndarray: (M,) bool, the box lies on the ray (t > 0).
    """
    rel = origin - centre
    c, s = np.cos(yaw), np.sin(yaw)
    o = (c * rel[:, 0] + s * rel[:, 1], c * rel[:, 1] - s * rel[:, 0], rel[:,
                                                                           2])
    dl = (c * d[0] + s * d[1], c * d[1] - s * d[0], d[2])
    t_lo = np.zeros(len(origin))
    t_hi = np.full(len(origin), np.inf)
    for o_, d_, h_ in zip(o, dl, half):
        if abs(d_) < 1e-12:
            t_hi = np.where(np.abs(o_) <= h_, t_hi, -np.inf)
            continue
        ta, tb = (-h_ - o_) / d_, (h_ - o_) / d_
        t_lo = np.maximum(t_lo, np.minimum(ta, tb))
        t_hi = np.minimum(t_hi, np.maximum(ta, tb))
    return t_lo <= t_hi


def _cylinder_blocks(origin: np.ndarray, d: np.ndarray, centre: np.ndarray,
                     z: np.ndarray, radius: float) -> np.ndarray:
    """Whether rays from many origins along one upward direction meet a
    vertical capped cylinder (see :func:`_box_blocks`)."""
    ox, oy = origin[:, 0] - centre[0], origin[:, 1] - centre[1]
    a = d[0] * d[0] + d[1] * d[1]
    b = 2.0 * (ox * d[0] + oy * d[1])
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t1, t2 = (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)
    tz0 = (z[0] - origin[:, 2]) / d[2]
    tz1 = (z[1] - origin[:, 2]) / d[2]
    t_in = np.maximum(np.maximum(t1, tz0), 0.0)
    t_out = np.minimum(t2, tz1)
    return (disc >= 0) & (t_in <= t_out)


def sun_visibility(prims: Primitives, points: np.ndarray,
                   normals: np.ndarray) -> np.ndarray:
    """Which surface points the sun reaches (cast shadows).

    A point is lit when it faces the sun and the ray from it towards
    :data:`SUN` meets no box or cylinder (the kerbs cast no shadow). Only
    primitives whose outline, seen from the sun, covers the point and
    which lie above it along the ray are tested.

    Args:
        prims (Primitives): the scene.
        points (np.ndarray): (M, 3) global surface points.
        normals (np.ndarray): (M, 3) their unit normals.

    Returns:
        np.ndarray: (M,) bool, True where the sun shines on the point.
    """
    lit = np.einsum('mj,j->m', normals, SUN) > 0
    idx = np.nonzero(lit)[0]
    if not len(idx):
        return lit
    origin = points[idx] + 1e-3 * normals[idx]
    basis = _sun_basis()
    proj = np.einsum('mj,ij->mi', origin, basis)
    order = np.argsort(proj[:, 0], kind='stable')
    q0 = proj[order, 0]
    corners = np.einsum('knj,ij->kni', primitive_corners(prims), basis)
    lo, hi = corners.min(1), corners.max(1)
    start = np.searchsorted(q0, lo[:, 0], side='left')
    stop = np.searchsorted(q0, hi[:, 0], side='right')
    shadow = np.zeros(len(idx), bool)
    nb = prims.num_boxes
    for k in np.nonzero(stop > start)[0]:
        cand = order[start[k]:stop[k]]
        p = proj[cand]
        cand = cand[(p[:, 1] >= lo[k, 1]) & (p[:, 1] <= hi[k, 1]) &
                    (p[:, 2] <= hi[k, 2])]
        cand = cand[~shadow[cand]]
        if not len(cand):
            continue
        if k < nb:
            hit = _box_blocks(origin[cand], SUN, prims.box_centre[k],
                              prims.box_half[k], prims.box_yaw[k])
        else:
            j = k - nb
            hit = _cylinder_blocks(origin[cand], SUN, prims.cyl_centre[j],
                                   prims.cyl_z[j], prims.cyl_radius[j])
        shadow[cand[hit]] = True
    lit[idx[shadow]] = False
    return lit


def shade(surf: Dict[str, np.ndarray],
          dirs: np.ndarray,
          footprint: np.ndarray,
          lit: Optional[np.ndarray] = None) -> np.ndarray:
    """Lambertian colour of surface points under the fixed sun.

    Args:
        surf (dict): from :func:`surface`, M points.
        dirs (np.ndarray): (M, 3) ray directions.
        footprint (np.ndarray): (M,) metres per pixel at the point, for
            texture filtering.
        lit (np.ndarray, optional): (M,) bool, the sun reaches the point
            (:func:`sun_visibility`); None: no shadows.

    Returns:
        np.ndarray: (M, 3) RGB in [0, 1].
    """
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    cos_view = np.abs(np.sum(unit * surf['normal'], 1))
    fp = footprint / np.maximum(cos_view, 0.2)
    base = albedo(surf, fp)
    direct = np.maximum(np.einsum('mj,j->m', surf['normal'], SUN), 0.0)
    if lit is not None:
        direct = direct * lit
    light = AMBIENT + (1 - AMBIENT) * direct
    return base * light[:, None]


def render_camera(prims: Primitives,
                  world_from_cam: np.ndarray,
                  cam2img: np.ndarray,
                  height: int,
                  width: int,
                  own_counts: bool = False,
                  shadows: bool = True) -> Dict[str, np.ndarray]:
    """Render one camera image with its dense depth and instance ids.

    Args:
        prims (Primitives): the scene at the camera's timestamp.
        world_from_cam (np.ndarray): (4, 4) camera -> global pose.
        cam2img (np.ndarray): (3, 3) intrinsics of the (scaled) image.
        height, width (int): image size.
        own_counts (bool): also count, per instance, the pixels it would
            cover without occlusion (for the visibility attribute).
        shadows (bool): cast shadows from the sun. Defaults to True.

    Returns:
        dict: ``rgb`` (H, W, 3) uint8, ``radiance`` (H, W, 3) float32
        (the same before quantisation, for a camera model), ``depth``
        (H, W) float32 metres (0: sky), ``instance`` (H, W) int64 (0: not
        an actor), and if asked ``own`` dict instance -> unoccluded pixel
        count.
    """
    rot, origin = world_from_cam[:3, :3], world_from_cam[:3, 3]
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    # Pixel centres at integer (u, v); unit z so that t is the depth.
    y = (v - cam2img[1, 2]) / cam2img[1, 1]
    x = (u - cam2img[0, 2] - cam2img[0, 1] * y) / cam2img[0, 0]
    dirs = np.einsum('hwj,ij->hwi', np.stack([x, y, np.ones_like(x)], -1), rot)
    windows = camera_windows(prims, origin, rot, cam2img, height, width,
                             CAMERA_MAX_RANGE)
    masks: Optional[Dict[int, np.ndarray]] = {} if own_counts else None
    hits = cast(prims, origin, dirs, windows, CAMERA_MAX_RANGE, masks)
    t = hits['t']
    hit = np.isfinite(t)
    rgb = np.zeros((height, width, 3))
    rgb[~hit] = sky(dirs[~hit])
    flat = np.nonzero(hit.ravel())[0]
    d = dirs.reshape(-1, 3)[flat]
    surf = surface(prims, origin, d, {
        k: val.ravel()[flat]
        for k, val in hits.items()
    })
    focal = 0.5 * (cam2img[0, 0] + cam2img[1, 1])
    lit = sun_visibility(prims, surf['point'],
                         surf['normal']) if shadows else None
    colour = shade(surf, d, t.ravel()[flat] / focal, lit)
    rgb.reshape(-1, 3)[flat] = colour
    instance = np.zeros(height * width, np.int64)
    instance[flat] = surf['instance']
    out = dict(
        rgb=np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8),
        radiance=rgb.astype(np.float32),
        depth=np.where(hit, t, 0.0).astype(np.float32),
        instance=instance.reshape(height, width))
    if own_counts:
        out['own'] = {k: int(m.sum()) for k, m in masks.items()}
    return out


def lidar_directions(azimuth_steps: int = LIDAR_AZIMUTH_STEPS) -> np.ndarray:
    """Unit beam directions in the LiDAR frame, (32, A, 3).

    Row ``r`` is ring ``r`` (0 = lowest beam); columns sweep the azimuth.
    """
    az = -np.pi + 2 * np.pi * (np.arange(azimuth_steps) + 0.5) / azimuth_steps
    el = LIDAR_ELEVATIONS[:, None]
    return np.stack([
        np.cos(el) * np.cos(az),
        np.cos(el) * np.sin(az),
        np.sin(el) * np.ones_like(az)
    ], -1)


def lidar_windows(prims: Primitives, origin: np.ndarray, azimuth0: float,
                  azimuth_steps: int,
                  max_range: float) -> List[Optional[Window]]:
    """Azimuth columns that may see each primitive.

    Args:
        prims (Primitives): the scene. origin (np.ndarray): (3,).
        azimuth0 (float): global azimuth of column 0; column ``j`` looks
            at ``azimuth0 + 2 pi j / azimuth_steps`` (to within the
            sensor's tilt, covered by a margin).
        azimuth_steps (int): number of columns.
        max_range (float): culling range.

    Returns:
        list: per primitive ``(slice(None), column indices)`` or None.
    """
    corners = primitive_corners(prims)
    rel = corners[..., :2] - origin[:2]
    centre = rel.mean(1)
    dist = np.linalg.norm(centre, axis=1)
    radius = np.linalg.norm(corners[:, 0] - corners[:, 7], axis=1) / 2
    az_c = np.arctan2(centre[:, 1], centre[:, 0])
    az = np.arctan2(rel[..., 1], rel[..., 0]) - az_c[:, None]
    az = np.mod(az + np.pi, 2 * np.pi) - np.pi
    margin = np.deg2rad(1.5)
    step = 2 * np.pi / azimuth_steps
    j0 = np.floor((az_c + az.min(1) - margin - azimuth0) / step).astype(int)
    j1 = np.ceil((az_c + az.max(1) + margin - azimuth0) / step).astype(int)
    culled = (dist - radius > max_range).tolist()
    whole = ((dist <= radius) | (j1 - j0 + 1 >= azimuth_steps) |
             (az.max(1) - az.min(1) > np.pi)).tolist()
    windows: List[Optional[Window]] = []
    for k, (a, b) in enumerate(zip(j0.tolist(), j1.tolist())):
        if culled[k]:
            windows.append(None)
        elif whole[k]:
            windows.append((slice(None), slice(None)))
        else:
            windows.append((slice(None), np.arange(a, b + 1) % azimuth_steps))
    return windows


def render_lidar(
        prims: Primitives,
        world_from_lidar: np.ndarray,
        azimuth_steps: int = LIDAR_AZIMUTH_STEPS) -> Dict[str, np.ndarray]:
    """Cast one LiDAR sweep (all beams at the same instant).

    Args:
        prims (Primitives): the scene at the sweep's timestamp.
        world_from_lidar (np.ndarray): (4, 4) LiDAR -> global pose.
        azimuth_steps (int): columns per revolution.

    Returns:
        dict: ``points`` (P, 5) float32 x, y, z (LiDAR frame), intensity
        (0-255), ring; ``points_global`` (P, 3) float64; ``instance`` (P,).
    """
    rot, origin = world_from_lidar[:3, :3], world_from_lidar[:3, 3]
    local = lidar_directions(azimuth_steps)
    dirs = np.einsum('raj,ij->rai', local, rot)
    azimuth0 = np.arctan2(local[0, 0, 1], local[0, 0, 0]) + np.arctan2(
        rot[1, 0], rot[0, 0])
    windows = lidar_windows(prims, origin, azimuth0, azimuth_steps,
                            LIDAR_MAX_RANGE)
    hits = cast(prims, origin, dirs, windows, LIDAR_MAX_RANGE)
    # Column-major order, as a spinning sensor reports its firings.
    order = np.nonzero(np.isfinite(hits['t']).T.ravel())[0]
    ring = order % dirs.shape[0]
    col = order // dirs.shape[0]
    sel = {k: val[ring, col] for k, val in hits.items()}
    d = dirs[ring, col]
    surf = surface(prims, origin, d, sel)
    cos_inc = np.abs(np.sum(d * surf['normal'], 1))
    # Reflectivity from the albedo at a coarse level of detail (cheap).
    reflect = albedo(surf, np.maximum(0.003 * sel['t'], 0.3)).mean(1)
    intensity = np.clip(255 * reflect * (0.25 + 0.75 * cos_inc), 0, 255)
    xyz = sel['t'][:, None] * local[ring, col]
    points = np.concatenate(
        [xyz, intensity[:, None], ring[:, None].astype(np.float64)], 1)
    return dict(
        points=points.astype(np.float32),
        points_global=surf['point'],
        instance=surf['instance'])
