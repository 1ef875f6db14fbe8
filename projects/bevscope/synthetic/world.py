"""The synthetic street world: road grid, static scenery, actors, ego path.

Everything lives in one global frame (x east, y north, z up, metres) with the
road at ``z = 0``. Roads form a square grid: a road along x at every
``y = j * BLOCK_PITCH`` and along y at every ``x = i * BLOCK_PITCH``. Traffic
keeps right; each direction has two driving lanes and a parking lane. The
blocks between roads are raised sidewalk slabs (the kerb is their side face)
carrying buildings and poles.

A :class:`World` is a pure function of ``(seed, scene_index, duration)``: the
static scenery, the actors (cars and pedestrians moving at constant velocity
along straight lines, or standing still) and the ego trajectory (lane
following with turns at intersections, slower in the turns). Time ``t`` is in
seconds from the scene start. Nothing here renders; see ``render.py``.
"""
from dataclasses import dataclass
from typing import Dict, List, Tuple

import numpy as np

BLOCK_PITCH = 70.0
LANE_WIDTH = 3.5
PARKING_WIDTH = 2.5
ROAD_HALF_WIDTH = 2 * LANE_WIDTH + PARKING_WIDTH
SIDEWALK_WIDTH = 4.0
KERB_HEIGHT = 0.15
EGO_LANE = 0.5 * LANE_WIDTH  # ego drives the inner lane, right of centre
FAST_LANE = 1.5 * LANE_WIDTH
PARKING_LANE = 2 * LANE_WIDTH + 0.5 * PARKING_WIDTH
TURN_RADIUS_RIGHT = 10.0
TURN_RADIUS_LEFT = 13.0
# Ego footprint (Renault Zoe): length, width, centre ahead of the rear axle.
EGO_LENGTH, EGO_WIDTH, EGO_CENTRE_AHEAD = 4.1, 1.73, 1.3
ANNOTATION_RANGE = 60.0
# Scenes start at this grid node so that the global frame stays positive
# (nuScenes' map masks cover x, y >= 0); MAP_SIZE bounds every route.
START_NODE = (4 * BLOCK_PITCH, 4 * BLOCK_PITCH)
MAP_SIZE = 8 * BLOCK_PITCH

# Material ids shared with render.py.
MAT_ROAD, MAT_BLOCK, MAT_BUILDING, MAT_POLE = 0, 1, 2, 3
MAT_CAR_BODY, MAT_CAR_CABIN, MAT_PEDESTRIAN = 4, 5, 6

CAR, PEDESTRIAN = 'car', 'pedestrian'


@dataclass
class Actor:
    """A car or pedestrian moving at constant velocity (or standing still).

    Attributes:
        kind (str): ``'car'`` or ``'pedestrian'``.
        size (tuple): ``(w, l, h)`` in metres, nuScenes' order.
        start (np.ndarray): (2,) xy of the box centre at ``t = 0``.
        velocity (np.ndarray): (2,) m/s in the global frame.
        yaw (float): heading of the box's length axis, radians.
        seed (int): texture seed (colours, patterns).
        index (int): 1-based index of the actor in its scene.
    """
    kind: str
    size: Tuple[float, float, float]
    start: np.ndarray
    velocity: np.ndarray
    yaw: float
    seed: int
    index: int = 0

    @property
    def moving(self) -> bool:
        """bool: whether the actor moves (its velocity is not zero)."""
        return bool(np.any(self.velocity != 0))

    def position(self, t: np.ndarray) -> np.ndarray:
        """Box-centre xy at time(s) ``t`` (s), shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=np.float64)
        return self.start + t[..., None] * self.velocity

    def centre(self, t: float) -> np.ndarray:
        """Box centre ``(x, y, z)`` at time ``t`` (the box stands on z=0)."""
        xy = self.position(t)
        return np.array([xy[0], xy[1], 0.5 * self.size[2]])


@dataclass
class Primitives:
    """Vectorised scene primitives at one instant.

    Boxes (K of them) are oriented about z; cylinders (C) are vertical.
    ``instance`` is the actor index (0 for static scenery).

    Attributes:
        box_centre (np.ndarray): (K, 3). box_half (np.ndarray): (K, 3).
        box_yaw (np.ndarray): (K,). box_material, box_seed, box_instance:
            (K,) int arrays.
        cyl_centre (np.ndarray): (C, 2) xy. cyl_z (np.ndarray): (C, 2)
            bottom and top z. cyl_radius (np.ndarray): (C,). cyl_yaw
            (np.ndarray): (C,) texture orientation. cyl_material, cyl_seed,
            cyl_instance: (C,) int arrays.
        ground_seed (int): texture seed of the road and the sidewalks.
    """
    box_centre: np.ndarray
    box_half: np.ndarray
    box_yaw: np.ndarray
    box_material: np.ndarray
    box_seed: np.ndarray
    box_instance: np.ndarray
    cyl_centre: np.ndarray
    cyl_z: np.ndarray
    cyl_radius: np.ndarray
    cyl_yaw: np.ndarray
    cyl_material: np.ndarray
    cyl_seed: np.ndarray
    cyl_instance: np.ndarray
    ground_seed: int = 0

    @property
    def num_boxes(self) -> int:
        """int: number of boxes."""
        return len(self.box_yaw)

    @property
    def num_cylinders(self) -> int:
        """int: number of cylinders."""
        return len(self.cyl_radius)


class EgoPath:
    """Ego trajectory: a lane-following polyline, time-parameterised.

    The ego origin (rear axle, on the ground) follows the polyline; its yaw is
    the path tangent. Speed is ``cruise`` on straights and ``turn_speed`` in
    turns with a smooth transition.

    Args:
        xy (np.ndarray): (P, 2) densely sampled path points.
        yaw (np.ndarray): (P,) unwrapped tangent heading at the points.
        curved (np.ndarray): (P,) bool, the point lies on a turn arc.
        cruise (float): cruising speed, m/s.
        turn_speed (float): speed in turns, m/s.
    """

    def __init__(self, xy: np.ndarray, yaw: np.ndarray, curved: np.ndarray,
                 cruise: float, turn_speed: float) -> None:
        step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(step)])
        self.xy, self.yaw = xy, yaw
        ds = float(np.median(step))
        window = max(1, int(round(15.0 / ds)))
        kernel = np.ones(window) / window
        slow = np.clip(
            np.convolve(curved.astype(np.float64), kernel, mode='same') * 2, 0,
            1)
        self.speed = cruise - (cruise - turn_speed) * slow
        dt = step / (0.5 * (self.speed[1:] + self.speed[:-1]))
        self.t = np.concatenate([[0.0], np.cumsum(dt)])

    @property
    def duration(self) -> float:
        """float: time (s) to drive the whole polyline."""
        return float(self.t[-1])

    def pose(self, t: np.ndarray) -> Dict[str, np.ndarray]:
        """Ego pose at time(s) ``t`` (s).

        Returns:
            dict: ``xy`` (..., 2), ``yaw`` (...,), ``speed`` (...,).
        """
        t = np.asarray(t, dtype=np.float64)
        if np.any(t < 0) or np.any(t > self.t[-1]):
            raise ValueError(f'time {t} outside the ego path '
                             f'[0, {self.t[-1]:.2f}] s')
        x = np.interp(t, self.t, self.xy[:, 0])
        y = np.interp(t, self.t, self.xy[:, 1])
        return dict(
            xy=np.stack([x, y], axis=-1),
            yaw=np.interp(t, self.t, self.yaw),
            speed=np.interp(t, self.t, self.speed))


@dataclass
class World:
    """One scene's world.

    Attributes:
        static (Primitives): scenery that never moves.
        actors (list[Actor]): cars and pedestrians (annotated objects).
        ego (EgoPath): ego trajectory.
        duration (float): scene length, s.
        seed (int): texture seed of the ground.
    """
    static: Primitives
    actors: List[Actor]
    ego: EgoPath
    duration: float
    seed: int

    def primitives(self, t: float) -> Primitives:
        """Static scenery plus the actors' primitives at time ``t`` (s)."""
        boxes, cyls = [], []
        for actor in self.actors:
            w, length, h = actor.size
            xy = actor.position(t)
            c, s = np.cos(actor.yaw), np.sin(actor.yaw)
            if actor.kind == CAR:
                body_top = 0.6 * h
                boxes.append(
                    (xy[0], xy[1], 0.5 * (0.15 + body_top), 0.5 * length,
                     0.5 * w, 0.5 * (body_top - 0.15), actor.yaw, MAT_CAR_BODY,
                     actor.seed, actor.index))
                back = -0.08 * length
                boxes.append(
                    (xy[0] + c * back, xy[1] + s * back, 0.5 * (body_top + h),
                     0.275 * length, 0.44 * w, 0.5 * (h - body_top), actor.yaw,
                     MAT_CAR_CABIN, actor.seed, actor.index))
            else:
                cyls.append(
                    (xy[0], xy[1], 0.0, h, 0.5 * min(w, length), actor.yaw,
                     MAT_PEDESTRIAN, actor.seed, actor.index))
        st = self.static
        if boxes:
            b = np.array(boxes, dtype=np.float64)
            box = (np.concatenate([st.box_centre, b[:, 0:3]]),
                   np.concatenate([st.box_half, b[:, 3:6]]),
                   np.concatenate([st.box_yaw, b[:, 6]]),
                   np.concatenate([st.box_material, b[:, 7].astype(int)]),
                   np.concatenate([st.box_seed, b[:, 8].astype(int)]),
                   np.concatenate([st.box_instance, b[:, 9].astype(int)]))
        else:
            box = (st.box_centre, st.box_half, st.box_yaw, st.box_material,
                   st.box_seed, st.box_instance)
        if cyls:
            c_ = np.array(cyls, dtype=np.float64)
            cyl = (np.concatenate([st.cyl_centre, c_[:, 0:2]]),
                   np.concatenate([st.cyl_z, c_[:, 2:4]]),
                   np.concatenate([st.cyl_radius, c_[:, 4]]),
                   np.concatenate([st.cyl_yaw, c_[:, 5]]),
                   np.concatenate([st.cyl_material, c_[:, 6].astype(int)]),
                   np.concatenate([st.cyl_seed, c_[:, 7].astype(int)]),
                   np.concatenate([st.cyl_instance, c_[:, 8].astype(int)]))
        else:
            cyl = (st.cyl_centre, st.cyl_z, st.cyl_radius, st.cyl_yaw,
                   st.cyl_material, st.cyl_seed, st.cyl_instance)
        return Primitives(*box, *cyl, ground_seed=self.seed)


def _right(h: np.ndarray) -> np.ndarray:
    """Unit vector to the right of heading ``h`` (2,)."""
    return np.array([h[1], -h[0]])


def _build_route(rng: np.random.Generator,
                 length: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lane-following route over the road grid, at least ``length`` long.

    The ego starts heading +x, 15-40 m before the intersection
    ``START_NODE``; the first intersection is a turn, later ones
    are a random choice of left, right or straight.

    Returns:
        tuple: ``xy`` (P, 2), ``yaw`` (P,) and ``curved`` (P,) bool.
    """
    step = 0.1
    pts, curved = [], []
    h = np.array([1.0, 0.0])
    node = np.array(START_NODE, dtype=np.float64)
    pos = node - rng.uniform(15.0, 40.0) * h + EGO_LANE * _right(h)
    total, first = 0.0, True
    while total < length:
        r = _right(h)
        turn = rng.choice(['left', 'right']) if first else rng.choice(
            ['left', 'right', 'straight'], p=[0.3, 0.3, 0.4])
        first = False
        if turn == 'right':
            radius = TURN_RADIUS_RIGHT
            start = node - (EGO_LANE + radius) * h + EGO_LANE * r
            centre = node - (EGO_LANE + radius) * h + (EGO_LANE + radius) * r
        elif turn == 'left':
            radius = TURN_RADIUS_LEFT
            start = node + (EGO_LANE - radius) * h + EGO_LANE * r
            centre = node + (EGO_LANE - radius) * h + (EGO_LANE - radius) * r
        else:
            start = node + (ROAD_HALF_WIDTH + 1.0) * h + EGO_LANE * r
        seg = np.dot(start - pos, h)
        n = max(1, int(np.ceil(seg / step)))
        line = pos + np.linspace(0, seg, n, endpoint=False)[:, None] * h
        pts.append(line)
        curved.append(np.zeros(n, bool))
        total += seg
        if turn == 'straight':
            pos = start
            node = node + BLOCK_PITCH * h
            continue
        n = int(np.ceil(0.5 * np.pi * radius / step))
        phi = np.linspace(0, 0.5 * np.pi, n, endpoint=False)[:, None]
        if turn == 'right':
            arc = centre + radius * (-np.cos(phi) * r + np.sin(phi) * h)
            new_h = r
        else:
            arc = centre + radius * (np.cos(phi) * r + np.sin(phi) * h)
            new_h = -r
        pts.append(arc)
        curved.append(np.ones(n, bool))
        total += 0.5 * np.pi * radius
        pos = centre + radius * h
        h = new_h
        node = node + BLOCK_PITCH * h
    pts.append(pos[None])
    curved.append(np.zeros(1, bool))
    xy = np.concatenate(pts)
    curved = np.concatenate(curved)
    d = np.diff(xy, axis=0)
    yaw = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    yaw = np.concatenate([yaw, yaw[-1:]])
    return xy, yaw, curved


def _rects_overlap(c1: np.ndarray, yaw1: np.ndarray, half1: np.ndarray,
                   c2: np.ndarray, yaw2: np.ndarray, half2: np.ndarray,
                   margin: float) -> np.ndarray:
    """Separating-axis overlap test of oriented rectangles over time.

    Args:
        c1, c2 (np.ndarray): (T, 2) centres. yaw1, yaw2 (np.ndarray): (T,).
        half1, half2 (np.ndarray): (2,) half length and half width.
        margin (float): extra clearance, metres.

    Returns:
        np.ndarray: (T,) bool, True where the (grown) rectangles overlap.
    """
    axes1 = np.stack([
        np.stack([np.cos(yaw1), np.sin(yaw1)], -1),
        np.stack([-np.sin(yaw1), np.cos(yaw1)], -1)
    ], 1)
    axes2 = np.stack([
        np.stack([np.cos(yaw2), np.sin(yaw2)], -1),
        np.stack([-np.sin(yaw2), np.cos(yaw2)], -1)
    ], 1)
    d = c2 - c1
    overlap = np.ones(len(c1), bool)
    for axis in np.concatenate([axes1, axes2], 1).transpose(1, 0, 2):
        r1 = (
            half1[0] * np.abs(np.sum(axes1[:, 0] * axis, -1)) +
            half1[1] * np.abs(np.sum(axes1[:, 1] * axis, -1)))
        r2 = (
            half2[0] * np.abs(np.sum(axes2[:, 0] * axis, -1)) +
            half2[1] * np.abs(np.sum(axes2[:, 1] * axis, -1)))
        overlap &= np.abs(np.sum(d * axis, -1)) <= r1 + r2 + margin
    return overlap


def _road_lines(xy: np.ndarray) -> List[Tuple[int, int]]:
    """Road lines the points lie on: ``(axis, index)``, axis 0 = along x."""
    lines = set()
    for axis in (0, 1):
        coord = xy[:, 1 - axis]
        idx = np.round(coord / BLOCK_PITCH)
        on = np.abs(coord - idx * BLOCK_PITCH) < ROAD_HALF_WIDTH
        lines.update((axis, int(i)) for i in np.unique(idx[on]))
    return sorted(lines)


def _make_car(rng: np.random.Generator, xy: np.ndarray, yaw: float,
              velocity: np.ndarray) -> Actor:
    size = (rng.uniform(1.7, 2.0), rng.uniform(4.0,
                                               4.9), rng.uniform(1.45, 1.8))
    return Actor(CAR, size, np.asarray(xy, float), np.asarray(velocity, float),
                 float(yaw), int(rng.integers(1, 2**31 - 1)))


def _make_pedestrian(rng: np.random.Generator, xy: np.ndarray, yaw: float,
                     speed: float) -> Actor:
    w = rng.uniform(0.55, 0.7)
    size = (w, w, rng.uniform(1.6, 1.9))
    v = speed * np.array([np.cos(yaw), np.sin(yaw)])
    return Actor(PEDESTRIAN, size, np.asarray(xy, float), v, float(yaw),
                 int(rng.integers(1, 2**31 - 1)))


def _lane_frame(axis: int, index: int) -> Tuple[np.ndarray, np.ndarray]:
    """Unit direction (+ along the road) and a point on the centre line."""
    direction = np.array([1.0, 0.0]) if axis == 0 else np.array([0.0, 1.0])
    origin = np.array([0.0, index * BLOCK_PITCH]) if axis == 0 else np.array(
        [index * BLOCK_PITCH, 0.0])
    return direction, origin


def _spawn_actors(rng: np.random.Generator, ego: EgoPath,
                  duration: float) -> List[Actor]:
    """Parked and moving cars and pedestrians around the ego route."""
    t = np.linspace(0.0, duration, int(duration * 20) + 1)
    pose = ego.pose(t)
    ego_xy = pose['xy']
    lines = _road_lines(ego_xy)
    candidates: List[Actor] = []
    for axis, index in lines:
        direction, origin = _lane_frame(axis, index)
        rel = ego_xy - origin
        along = rel[:, 0] * direction[0] + rel[:, 1] * direction[1]
        lateral = rel[:, 1] * direction[0] - rel[:, 0] * direction[1]
        on = np.abs(lateral) < ROAD_HALF_WIDTH
        lo, hi = along[on].min() - 80.0, along[on].max() + 80.0
        # Parked cars along both parking lanes, away from intersections.
        for side in (-1.0, 1.0):
            heading = direction if side < 0 else -direction
            yaw = float(np.arctan2(heading[1], heading[0]))
            a = lo
            while a < hi:
                a += rng.uniform(5.5, 14.0)
                offset = a - np.round(a / BLOCK_PITCH) * BLOCK_PITCH
                if abs(offset) < ROAD_HALF_WIDTH + 6.0 or rng.random() < 0.35:
                    continue
                xy = origin + a * direction + side * PARKING_LANE * np.array(
                    [-direction[1], direction[0]])
                candidates.append(_make_car(rng, xy, yaw, np.zeros(2)))
        # Moving cars, timed to be near the ego while it drives this road.
        times = t[on]
        for _ in range(int(rng.integers(3, 6))):
            tc = float(rng.choice(times))
            ec = float(np.interp(tc, t, along))
            same = rng.random() < 0.4
            # +1 where the ego drives towards +direction on this road.
            ego_dir = 1.0 if np.interp(tc, t[1:], np.diff(along)) >= 0 \
                else -1.0
            heading = (ego_dir if same else -ego_dir) * direction
            right = np.array([heading[1], -heading[0]])
            if same:
                speed = rng.uniform(11.0, 15.0)
                lane = FAST_LANE
                ahead = rng.uniform(-45.0, 10.0)
            else:
                speed = rng.uniform(8.0, 15.0)
                lane = EGO_LANE if rng.random() < 0.5 else FAST_LANE
                ahead = rng.uniform(15.0, 90.0)
            pos_c = origin + (ec + ego_dir * ahead) * direction + lane * right
            start = pos_c - speed * heading * tc
            yaw = float(np.arctan2(heading[1], heading[0]))
            candidates.append(_make_car(rng, start, yaw, speed * heading))
        # Pedestrians on both sidewalks.
        for side in (-1.0, 1.0):
            for _ in range(int(rng.integers(2, 5))):
                a = rng.uniform(lo + 60.0, hi - 60.0)
                offset = a - np.round(a / BLOCK_PITCH) * BLOCK_PITCH
                if abs(offset) < ROAD_HALF_WIDTH + 2.0:
                    continue
                lat = side * (ROAD_HALF_WIDTH + rng.uniform(1.6, 3.2))
                xy = origin + a * direction + lat * np.array(
                    [-direction[1], direction[0]])
                if rng.random() < 0.3:
                    yaw = float(rng.uniform(-np.pi, np.pi))
                    candidates.append(_make_pedestrian(rng, xy, yaw, 0.0))
                else:
                    heading = direction * rng.choice([-1.0, 1.0])
                    yaw = float(np.arctan2(heading[1], heading[0]))
                    candidates.append(
                        _make_pedestrian(rng, xy, yaw, rng.uniform(0.9, 1.7)))
    # Keep actors that never collide with the ego or a kept actor, and that
    # come within the annotation range of the ego at least once.
    ego_c = ego_xy + EGO_CENTRE_AHEAD * np.stack(
        [np.cos(pose['yaw']), np.sin(pose['yaw'])], -1)
    ego_half = np.array([EGO_LENGTH, EGO_WIDTH]) / 2
    kept: List[Actor] = []
    for actor in candidates:
        xy = actor.position(t)
        if np.min(np.linalg.norm(xy - ego_xy, axis=1)) > ANNOTATION_RANGE:
            continue
        yaw = np.full(len(t), actor.yaw)
        half = np.array([actor.size[1], actor.size[0]]) / 2
        if np.any(
                _rects_overlap(ego_c, pose['yaw'], ego_half, xy, yaw, half,
                               1.0)):
            continue
        clash = False
        for other in kept:
            if np.max(np.abs(other.position(t) - xy)) > 1e3 or np.min(
                    np.linalg.norm(other.position(t) - xy, axis=1)) > 8.0:
                continue
            if np.any(
                    _rects_overlap(
                        other.position(t), np.full(len(t), other.yaw),
                        np.array([other.size[1], other.size[0]]) / 2, xy, yaw,
                        half, 0.3)):
                clash = True
                break
        if not clash:
            kept.append(actor)
    for i, actor in enumerate(kept):
        actor.index = i + 1
    return kept


def _spawn_static(rng: np.random.Generator, route: np.ndarray) -> Primitives:
    """Buildings and poles on the blocks around the route.

    The blocks' sidewalk slabs themselves are part of the ground height field
    (``render.cast_ground``), not primitives.
    """
    boxes, cyls = [], []
    lo = np.floor((route.min(0) - 150.0) / BLOCK_PITCH).astype(int)
    hi = np.ceil((route.max(0) + 150.0) / BLOCK_PITCH).astype(int)
    inner = BLOCK_PITCH / 2 - ROAD_HALF_WIDTH
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            c = (np.array([i, j]) + 0.5) * BLOCK_PITCH
            near = np.min(np.max(np.abs(route - c), axis=1))
            if near > 130.0:
                continue
            # Buildings along the four sides, set back behind the sidewalk.
            for k in range(4):
                yaw = 0.5 * np.pi * k
                along_v = np.array([np.cos(yaw), np.sin(yaw)])
                out_v = np.array([along_v[1], -along_v[0]])
                a = -inner + rng.uniform(0.0, 4.0)
                while a < inner - 6.0:
                    width = min(rng.uniform(8.0, 25.0), inner - a)
                    depth = rng.uniform(8.0, 18.0)
                    height = rng.choice(
                        [rng.uniform(5.0, 12.0),
                         rng.uniform(12.0, 40.0)])
                    setback = SIDEWALK_WIDTH + rng.uniform(0.0, 2.5)
                    mid = c + (a + width / 2) * along_v + (inner - setback -
                                                           depth / 2) * out_v
                    half_x, half_y = (width / 2, depth / 2) if k % 2 == 0 \
                        else (depth / 2, width / 2)
                    boxes.append(
                        (mid[0], mid[1], KERB_HEIGHT + height / 2, half_x,
                         half_y, height / 2, 0.0, MAT_BUILDING,
                         int(rng.integers(1, 2**31 - 1))))
                    a += width + rng.uniform(0.0, 7.0)
                # Poles along the kerb.
                a = -inner + rng.uniform(3.0, 12.0)
                while a < inner - 3.0:
                    p = c + a * along_v + (inner - 0.6) * out_v
                    cyls.append((p[0], p[1], KERB_HEIGHT,
                                 KERB_HEIGHT + rng.uniform(4.0, 8.0),
                                 rng.uniform(0.09, 0.16), 0.0, MAT_POLE,
                                 int(rng.integers(1, 2**31 - 1))))
                    a += rng.uniform(15.0, 30.0)
    b = np.array(boxes, dtype=np.float64).reshape(-1, 9)
    cy = np.array(cyls, dtype=np.float64).reshape(-1, 8)
    return Primitives(
        box_centre=b[:, 0:3],
        box_half=b[:, 3:6],
        box_yaw=b[:, 6],
        box_material=b[:, 7].astype(int),
        box_seed=b[:, 8].astype(int),
        box_instance=np.zeros(len(b), int),
        cyl_centre=cy[:, 0:2],
        cyl_z=cy[:, 2:4],
        cyl_radius=cy[:, 4],
        cyl_yaw=cy[:, 5],
        cyl_material=cy[:, 6].astype(int),
        cyl_seed=cy[:, 7].astype(int),
        cyl_instance=np.zeros(len(cy), int))


def build_world(seed: int, scene_index: int, duration: float) -> World:
    """Build the world of one scene, a pure function of its arguments.

    Args:
        seed (int): dataset seed.
        scene_index (int): index of the scene in the dataset.
        duration (float): scene length in seconds (the ego path covers it).

    Returns:
        World: scenery, actors and ego path.
    """
    rng = np.random.default_rng([seed, scene_index])
    cruise = rng.uniform(8.0, 11.0)
    turn_speed = rng.uniform(4.0, 5.5)
    xy, yaw, curved = _build_route(rng, cruise * duration + 60.0)
    ego = EgoPath(xy, yaw, curved, cruise, turn_speed)
    if ego.duration < duration:
        raise RuntimeError('ego path shorter than the scene')
    route = ego.pose(np.linspace(0.0, duration, 50))['xy']
    static = _spawn_static(rng, route)
    actors = _spawn_actors(rng, ego, duration)
    return World(
        static=static,
        actors=actors,
        ego=ego,
        duration=duration,
        seed=int(rng.integers(1, 2**31 - 1)))
