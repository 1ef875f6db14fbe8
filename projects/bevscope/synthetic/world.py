"""The synthetic street world: road grid, static scenery, actors, ego path.

Everything lives in one global frame (x east, y north, z up, metres) with the
road at ``z = 0``. Roads form a square grid: a road along x at every
``y = j * BLOCK_PITCH`` and along y at every ``x = i * BLOCK_PITCH``. Traffic
keeps right; each direction has two driving lanes and a parking lane. The
blocks between roads are raised sidewalk slabs (the kerb is their side face)
carrying buildings and poles.

A :class:`World` is a pure function of ``(seed, scene_index, duration,
traffic, key_times)``: the static scenery, the actors (objects of the ten
nuScenes detection classes, parked, driving, riding, walking or crossing at
constant velocity along straight lines, or standing still) and the ego
trajectory (lane following with turns at intersections, slower in the
turns). Time ``t`` is in seconds from the scene start. Nothing here renders;
see ``render.py``.

Traffic (the project's choice, so that the dynamic subset of the evaluation
is a real subset): ``'busy'`` scenes have fast movers (> 10 m/s) throughout,
``'quiet'`` scenes none at all (every mover at most 8.5 m/s), and ``'mixed'``
scenes have them near the ego only during a window of about half the
keyframes: outside it at most one fast mover is annotated at a time.
"""
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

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
# Speeds: "fast" as the depth metric's dynamic subset counts it (m/s), and
# the top speed of every mover of a quiet scene.
FAST_SPEED = 10.0
SLOW_MAX_SPEED = 8.5
TRAFFIC = ('busy', 'quiet', 'mixed')

# Material ids shared with render.py.
MAT_ROAD, MAT_BLOCK, MAT_BUILDING, MAT_POLE = 0, 1, 2, 3
MAT_CAR_BODY, MAT_CAR_CABIN, MAT_PEDESTRIAN = 4, 5, 6
MAT_CONE, MAT_BARRIER = 7, 8
# Paint index (``textures.PAINTS``) of construction machines: yellow.
YELLOW_PAINT = 6


@dataclass(frozen=True)
class ObjectClass:
    """One nuScenes detection class as the world builds it.

    Attributes:
        category (str): nuScenes category name.
        size (tuple): mean ``(w, l, h)`` in metres (nuScenes' class
            statistics, as mmdet3d's FCOS3D ``base_dims``); objects draw
            each dimension within +-12 % of it.
        static (str): attribute when standing still ('' for none; the
            choice mmdet3d's ``NuScenesMetric`` makes for a box without
            speed).
        moving (str): attribute when moving ('' for none).
    """
    category: str
    size: Tuple[float, float, float]
    static: str
    moving: str


#: The ten detection classes, in mmdet3d's nuScenes order.
CLASSES: Dict[str, ObjectClass] = {
    'car':
    ObjectClass('vehicle.car', (1.96, 4.62, 1.73), 'vehicle.parked',
                'vehicle.moving'),
    'truck':
    ObjectClass('vehicle.truck', (2.51, 6.93, 2.83), 'vehicle.parked',
                'vehicle.moving'),
    'trailer':
    ObjectClass('vehicle.trailer', (2.94, 12.56, 3.89), 'vehicle.parked',
                'vehicle.moving'),
    'bus':
    ObjectClass('vehicle.bus.rigid', (2.95, 11.22, 3.50), 'vehicle.stopped',
                'vehicle.moving'),  # a standing bus waits at a stop
    'construction_vehicle':
    ObjectClass('vehicle.construction', (2.85, 6.68, 3.21), 'vehicle.parked',
                'vehicle.moving'),
    'bicycle':
    ObjectClass('vehicle.bicycle', (0.61, 1.70, 1.29), 'cycle.without_rider',
                'cycle.with_rider'),
    'motorcycle':
    ObjectClass('vehicle.motorcycle', (0.78, 2.11, 1.46),
                'cycle.without_rider', 'cycle.with_rider'),
    'pedestrian':
    ObjectClass('human.pedestrian.adult', (0.67, 0.73, 1.77),
                'pedestrian.standing', 'pedestrian.moving'),
    'traffic_cone':
    ObjectClass('movable_object.trafficcone', (0.41, 0.41, 1.08), '', ''),
    'barrier':
    ObjectClass('movable_object.barrier', (2.52, 0.50, 0.99), '', ''),
}
CYCLES = ('bicycle', 'motorcycle')


@dataclass
class Actor:
    """An annotated object moving at constant velocity (or standing still).

    Attributes:
        cls (str): detection class, a key of :data:`CLASSES`.
        size (tuple): ``(w, l, h)`` in metres, nuScenes' order.
        start (np.ndarray): (2,) xy of the box centre at ``t = 0``.
        velocity (np.ndarray): (2,) m/s in the global frame.
        yaw (float): heading of the box's length axis, radians.
        seed (int): texture seed (colours, patterns).
        index (int): 1-based index of the actor in its scene.
        rider (bool): a bicycle or motorcycle carries its rider (inside its
            box, as nuScenes annotates them).
    """
    cls: str
    size: Tuple[float, float, float]
    start: np.ndarray
    velocity: np.ndarray
    yaw: float
    seed: int
    index: int = 0
    rider: bool = False

    @property
    def moving(self) -> bool:
        """bool: whether the actor moves (its velocity is not zero)."""
        return bool(np.any(self.velocity != 0))

    @property
    def speed(self) -> float:
        """float: speed, m/s."""
        return float(np.linalg.norm(self.velocity))

    @property
    def category(self) -> str:
        """str: nuScenes category name."""
        return CLASSES[self.cls].category

    @property
    def attribute(self) -> str:
        """str: nuScenes attribute name, '' for cones and barriers."""
        spec = CLASSES[self.cls]
        if self.cls in CYCLES:
            return spec.moving if self.rider else spec.static
        return spec.moving if self.moving else spec.static

    def position(self, t: np.ndarray) -> np.ndarray:
        """Box-centre xy at time(s) ``t`` (s), shape ``t.shape + (2,)``."""
        t = np.asarray(t, dtype=np.float64)
        return self.start + t[..., None] * self.velocity

    def centre(self, t: float) -> np.ndarray:
        """Box centre ``(x, y, z)`` at time ``t`` (the box stands on z=0)."""
        xy = self.position(t)
        return np.array([xy[0], xy[1], 0.5 * self.size[2]])

    def parts(self) -> Tuple[list, list]:
        """The actor's primitives in its own frame, all inside its box.

        x runs along the length (heading), y across, z up from the road.

        Returns:
            tuple: boxes ``(x, y, z0, z1, half_l, half_w, material,
            seed)`` and vertical cylinders ``(x, y, z0, z1, radius,
            material, seed)``.
        """
        w, ln, h = self.size
        s = self.seed
        body, cabin = MAT_CAR_BODY, MAT_CAR_CABIN
        boxes, cyls = [], []
        if self.cls == 'car':
            boxes += [(0.0, 0.0, 0.15, 0.6 * h, ln / 2, w / 2, body, s),
                      (-0.08 * ln, 0.0, 0.6 * h, h, 0.275 * ln, 0.44 * w,
                       cabin, s)]
        elif self.cls == 'truck':
            cab = 0.26 * ln
            boxes += [(ln / 2 - cab / 2, 0.0, 0.35, 0.55 * h, cab / 2, w / 2,
                       body, s),
                      (ln / 2 - cab / 2, 0.0, 0.55 * h, 0.85 * h, 0.45 * cab,
                       0.47 * w, cabin, s),
                      (-(cab + 0.15) / 2, 0.0, 0.45, h, (ln - cab - 0.15) / 2,
                       w / 2, body, s + 1)]
        elif self.cls == 'bus':
            boxes += [(0.0, 0.0, 0.3, 0.45 * h, ln / 2, w / 2, body, s),
                      (0.0, 0.0, 0.45 * h, 0.82 * h, ln / 2, w / 2, cabin, s),
                      (0.0, 0.0, 0.82 * h, h, ln / 2, w / 2, body, s)]
        elif self.cls == 'trailer':
            boxes += [(-0.15 * ln, 0.0, 0.35, 1.15, 0.3 * ln, 0.4 * w, body,
                       s + 2), (0.0, 0.0, 1.15, h, ln / 2, w / 2, body, s)]
        elif self.cls == 'construction_vehicle':
            y = s - s % 8 + YELLOW_PAINT
            boxes += [
                (0.0, 0.0, 0.35, 0.42 * h, ln / 2, w / 2, body, y),
                (-0.22 * ln, 0.0, 0.42 * h, h, 0.2 * ln, 0.42 * w, cabin, y),
                (0.2 * ln, 0.0, 0.55 * h, 0.68 * h, 0.22 * ln, 0.12 * w, body,
                 y),
                (0.44 * ln, 0.0, 0.2, 0.5 * h, 0.06 * ln, 0.45 * w, body, y)
            ]
        elif self.cls in CYCLES:
            top = 0.9 * min(h, 1.1)
            half_w = 0.16 * w if self.cls == 'bicycle' else 0.3 * w
            boxes.append((0.0, 0.0, 0.25, top, 0.47 * ln, half_w, body, s))
            if self.rider:
                cyls.append(
                    (-0.08 * ln, 0.0, 0.7, h, 0.45 * w, MAT_PEDESTRIAN, s))
        elif self.cls == 'pedestrian':
            cyls.append(
                (0.0, 0.0, 0.0, h, 0.5 * min(w, ln), MAT_PEDESTRIAN, s))
        elif self.cls == 'traffic_cone':
            boxes.append((0.0, 0.0, 0.0, 0.05, ln / 2, w / 2, MAT_CONE, s))
            cyls.append((0.0, 0.0, 0.05, h, 0.3 * w, MAT_CONE, s))
        elif self.cls == 'barrier':
            boxes.append((0.0, 0.0, 0.0, h, ln / 2, w / 2, MAT_BARRIER, s))
        else:
            raise ValueError(f'unknown object class {self.cls}')
        return boxes, cyls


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
        actors (list[Actor]): the annotated objects.
        ego (EgoPath): ego trajectory.
        duration (float): scene length, s.
        seed (int): texture seed of the ground.
        traffic (str): the scene's traffic, one of :data:`TRAFFIC`.
    """
    static: Primitives
    actors: List[Actor]
    ego: EgoPath
    duration: float
    seed: int
    traffic: str = 'busy'

    def primitives(self, t: float) -> Primitives:
        """Static scenery plus the actors' primitives at time ``t`` (s)."""
        boxes, cyls = [], []
        for actor in self.actors:
            xy = actor.position(t)
            c, s = np.cos(actor.yaw), np.sin(actor.yaw)
            parts_box, parts_cyl = actor.parts()
            for x, y, z0, z1, hl, hw, mat, seed in parts_box:
                boxes.append((xy[0] + c * x - s * y, xy[1] + s * x + c * y,
                              0.5 * (z0 + z1), hl, hw, 0.5 * (z1 - z0),
                              actor.yaw, mat, seed, actor.index))
            for x, y, z0, z1, r, mat, seed in parts_cyl:
                cyls.append((xy[0] + c * x - s * y, xy[1] + s * x + c * y, z0,
                             z1, r, actor.yaw, mat, seed, actor.index))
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


def annotated_keyframes(actor: Actor, key_t: np.ndarray,
                        ego_xy: np.ndarray) -> np.ndarray:
    """Keyframes at which an actor is annotated.

    The span from the first to the last keyframe where the actor is within
    :data:`ANNOTATION_RANGE` of the ego; the closest keyframe alone if it is
    never that close.

    Args:
        actor (Actor): the object.
        key_t (np.ndarray): (K,) keyframe times, s.
        ego_xy (np.ndarray): (K, 2) ego positions at those times.

    Returns:
        np.ndarray: (S,) int keyframe indices, ascending.
    """
    dist = np.linalg.norm(actor.position(key_t) - ego_xy, axis=1)
    near = np.nonzero(dist <= ANNOTATION_RANGE)[0]
    if len(near):
        return np.arange(near[0], near[-1] + 1)
    return np.array([int(np.argmin(dist))])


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


def _lane_frame(axis: int, index: int) -> Tuple[np.ndarray, np.ndarray]:
    """Unit direction (+ along the road) and a point on the centre line."""
    direction = np.array([1.0, 0.0]) if axis == 0 else np.array([0.0, 1.0])
    origin = np.array([0.0, index * BLOCK_PITCH]) if axis == 0 else np.array(
        [index * BLOCK_PITCH, 0.0])
    return direction, origin


def _left(direction: np.ndarray) -> np.ndarray:
    """Unit vector to the left of a road direction (2,)."""
    return np.array([-direction[1], direction[0]])


def _draw_size(rng: np.random.Generator, cls: str,
               rider: bool) -> Tuple[float, float, float]:
    """``(w, l, h)`` of a new object: the class mean +-12 % per dimension.

    Cycles are taller with their rider (nuScenes' boxes include him).
    """
    mean = np.array(CLASSES[cls].size)
    w, length, h = mean * rng.uniform(0.88, 1.12, 3)
    if cls == 'bicycle':
        h = rng.uniform(1.55, 1.8) if rider else rng.uniform(0.95, 1.1)
    elif cls == 'motorcycle':
        h = rng.uniform(1.4, 1.6) if rider else rng.uniform(1.05, 1.25)
    return float(w), float(length), float(h)


def _make(rng: np.random.Generator,
          cls: str,
          xy: np.ndarray,
          yaw: float,
          velocity: Sequence[float] = (0.0, 0.0),
          rider: bool = False) -> Actor:
    """A new actor of class ``cls`` with a drawn size and texture seed."""
    return Actor(
        cls,
        _draw_size(rng, cls, rider),
        np.asarray(xy, float),
        np.asarray(velocity, float),
        float(yaw),
        int(rng.integers(1, 2**31 - 1)),
        rider=rider)


def _heading_yaw(heading: np.ndarray) -> float:
    return float(np.arctan2(heading[1], heading[0]))


def _clear_of_junction(a: float, half_length: float, margin: float) -> bool:
    """Whether an object at ``a`` along a road keeps clear of junctions."""
    offset = a - np.round(a / BLOCK_PITCH) * BLOCK_PITCH
    return abs(offset) - half_length >= ROAD_HALF_WIDTH + margin


class _Placer:
    """Keeps the actors that fit: no collision, near the ego at some time.

    Args:
        ego (EgoPath): the ego trajectory.
        duration (float): scene length, s.
        key_t (np.ndarray): (K,) keyframe times, s.
        window (np.ndarray, optional): (K,) bool, the keyframes of a mixed
            scene where fast movers may gather; None: no rule.
    """

    def __init__(self, ego: EgoPath, duration: float, key_t: np.ndarray,
                 window: Optional[np.ndarray]) -> None:
        self.t = np.linspace(0.0, duration, int(duration * 20) + 1)
        pose = ego.pose(self.t)
        self.ego_xy, self.ego_yaw = pose['xy'], pose['yaw']
        self.ego_c = self.ego_xy + EGO_CENTRE_AHEAD * np.stack(
            [np.cos(self.ego_yaw), np.sin(self.ego_yaw)], -1)
        self.ego_half = np.array([EGO_LENGTH, EGO_WIDTH]) / 2
        self.key_t = key_t
        self.key_xy = ego.pose(key_t)['xy']
        self.window = window
        self.fast_count = np.zeros(len(key_t), int)
        self.kept: List[Actor] = []
        self._xy: List[np.ndarray] = []
        self._reach: List[float] = []

    def add(self, actor: Actor) -> bool:
        """Keep ``actor`` if it fits; return whether it was kept."""
        xy = actor.position(self.t)
        if np.min(np.linalg.norm(xy - self.ego_xy, axis=1)) > ANNOTATION_RANGE:
            return False
        yaw = np.full(len(self.t), actor.yaw)
        half = np.array([actor.size[1], actor.size[0]]) / 2
        if np.any(
                _rects_overlap(self.ego_c, self.ego_yaw, self.ego_half, xy,
                               yaw, half, 1.0)):
            return False
        span = None
        if actor.speed > FAST_SPEED:
            span = annotated_keyframes(actor, self.key_t, self.key_xy)
            if len(span) < 2:  # a single annotation has no velocity
                span = None
        if span is not None and self.window is not None:
            inside = self.window[span]
            if np.any(self.fast_count[span[~inside]] >= 1) or not np.any(
                    self.fast_count[span[inside]] < 2):
                return False
        reach = float(np.hypot(*half))
        if self._xy:
            gap = np.linalg.norm(np.stack(self._xy) - xy, axis=2).min(1)
            close = np.nonzero(gap <= np.array(self._reach) + reach + 0.3)[0]
            for k in close:
                other = self.kept[k]
                if np.any(
                        _rects_overlap(
                            self._xy[k], np.full(len(self.t), other.yaw),
                            np.array([other.size[1], other.size[0]]) / 2, xy,
                            yaw, half, 0.3)):
                    return False
        self.kept.append(actor)
        self._xy.append(xy)
        self._reach.append(reach)
        if span is not None:
            self.fast_count[span] += 1
        return True

    def add_all(self, actors: List[Actor]) -> bool:
        """Keep all of ``actors`` or none of them."""
        n = len(self.kept)
        saved = self.fast_count.copy()
        if all(self.add(actor) for actor in actors):
            return True
        del self.kept[n:], self._xy[n:], self._reach[n:]
        self.fast_count = saved
        return False

    def line_at(self, t: float) -> Optional[dict]:
        """The road the ego drives along at time ``t`` (None in a turn).

        Returns:
            dict: ``direction`` (2,), ``origin`` (2,), ``along`` (the ego's
            coordinate along ``direction``) and ``sign`` (+1 if the ego
            heads along ``direction``).
        """
        i = int(np.argmin(np.abs(self.t - t)))
        xy, yaw = self.ego_xy[i], self.ego_yaw[i]
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        for axis in (0, 1):
            index = int(np.round(xy[1 - axis] / BLOCK_PITCH))
            direction, origin = _lane_frame(axis, index)
            lateral = xy[1 - axis] - index * BLOCK_PITCH
            cos = float(heading @ direction)
            if abs(lateral) < ROAD_HALF_WIDTH and abs(cos) > 0.97:
                return dict(
                    direction=direction,
                    origin=origin,
                    along=float(xy @ direction),
                    sign=1.0 if cos > 0 else -1.0)
        return None


def _kerbside(rng: np.random.Generator, cls: str, line: dict, a: float,
              side: float, lateral: float, **kwargs) -> Actor:
    """A standing object at ``a`` along a road, ``lateral`` m off centre."""
    direction = line['direction']
    heading = direction if side < 0 else -direction
    xy = line['origin'] + a * direction + side * lateral * _left(direction)
    return _make(rng, cls, xy, _heading_yaw(heading), **kwargs)


def _work_zone(rng: np.random.Generator, line: dict, a: float,
               side: float) -> List[Actor]:
    """A parked construction vehicle, a barrier and cones behind it."""
    machine = _kerbside(rng, 'construction_vehicle', line, a, side,
                        PARKING_LANE)
    # Along-road unit pointing backwards with respect to that lane's traffic.
    back = 1.0 if side > 0 else -1.0
    gap = machine.size[1] / 2
    zone = [
        machine,
        _kerbside(rng, 'barrier', line, a + back * (gap + 1.2), side,
                  PARKING_LANE)
    ]
    for i in range(int(rng.integers(2, 5))):
        cone = _kerbside(rng, 'traffic_cone', line,
                         a + back * (gap + 2.8 + 2.2 * i), side,
                         PARKING_LANE - 0.9 + 0.45 * i)
        cone.yaw = float(rng.uniform(-np.pi, np.pi))
        zone.append(cone)
    return zone


def _guaranteed(rng: np.random.Generator, placer: _Placer) -> None:
    """One object of every class standing near the ego at a keyframe.

    Each is placed at a random keyframe 6 m behind to 22 m ahead of the ego
    on its road (in the devkit's evaluation range of every class), so that
    every scene annotates all ten classes.
    """
    groups = [
        'work_zone', 'bus', 'trailer', 'truck', 'car', 'motorcycle', 'bicycle',
        'pedestrian'
    ]
    for group in groups:
        for _ in range(60):
            line = placer.line_at(float(rng.choice(placer.key_t)))
            if line is None:
                continue
            a = line['along'] + line['sign'] * rng.uniform(-6.0, 22.0)
            side = float(rng.choice([-1.0, 1.0]))
            if group == 'work_zone':
                actors = _work_zone(rng, line, a, side)
            elif group == 'pedestrian':
                actors = [
                    _kerbside(rng, 'pedestrian', line, a, side,
                              ROAD_HALF_WIDTH + rng.uniform(1.6, 3.2))
                ]
                actors[0].yaw = float(rng.uniform(-np.pi, np.pi))
            else:
                lateral = PARKING_LANE + (0.6 if group in CYCLES else 0.0)
                actors = [_kerbside(rng, group, line, a, side, lateral)]
            clear = all(
                _clear_of_junction(
                    float((act.start -
                           line['origin']) @ line['direction']), 0.5 *
                    act.size[1], 2.0) for act in actors)
            if clear and placer.add_all(actors):
                break


def _populate_road(rng: np.random.Generator, placer: _Placer, axis: int,
                   index: int, traffic: str) -> None:
    """Parked, driving, riding, walking and crossing objects on one road."""
    t, ego_xy = placer.t, placer.ego_xy
    direction, origin = _lane_frame(axis, index)
    rel = ego_xy - origin
    along = rel @ direction
    lateral = rel[:, 1] * direction[0] - rel[:, 0] * direction[1]
    on = np.abs(lateral) < ROAD_HALF_WIDTH
    if not on.any():
        return
    lo, hi = along[on].min() - 80.0, along[on].max() + 80.0
    line = dict(direction=direction, origin=origin)
    # Parked vehicles and cycles along both parking lanes.
    parked = ['car', 'truck', 'trailer', 'motorcycle', 'bicycle']
    for side in (-1.0, 1.0):
        a = lo
        while a < hi:
            cls = str(rng.choice(parked, p=[0.8, 0.07, 0.03, 0.05, 0.05]))
            actor = _kerbside(rng, cls, line, 0.0, side,
                              PARKING_LANE + (0.6 if cls in CYCLES else 0.0))
            length = actor.size[1]
            a += rng.uniform(0.8, 6.0) + length
            centre = a - length / 2
            if rng.random() < 0.35 or not _clear_of_junction(
                    centre, length / 2, 3.5):
                continue
            actor.start = actor.start + centre * direction
            placer.add(actor)
        if rng.random() < 0.3:
            a = rng.uniform(lo + 40.0, hi - 40.0)
            if _clear_of_junction(a, 15.0, 3.0):
                placer.add_all(_work_zone(rng, line, a, side))
    times = t[on]

    def mover(cls: str,
              speed_range: Tuple[float, float],
              same: bool,
              lane: float,
              ahead: Tuple[float, float],
              rider: bool = False) -> Actor:
        """A constant-velocity mover, ``ahead`` of the ego at a time while
        the ego drives this road."""
        tc = float(rng.choice(times))
        ec = float(np.interp(tc, t, along))
        ego_dir = 1.0 if np.interp(tc, t[1:], np.diff(along)) >= 0 else -1.0
        heading = (ego_dir if same else -ego_dir) * direction
        speed = rng.uniform(*speed_range)
        pos = origin + (ec + ego_dir * rng.uniform(*ahead)) * direction + (
            lane * np.array([heading[1], -heading[0]]))
        return _make(
            rng,
            cls,
            pos - speed * heading * tc,
            _heading_yaw(heading),
            speed * heading,
            rider=rider)

    # Motor traffic: fast in busy scenes, slow otherwise.
    fast = traffic == 'busy'
    classes, probs = ['car', 'truck', 'bus',
                      'motorcycle'], [0.72, 0.12, 0.06, 0.10]
    for _ in range(int(rng.integers(4, 7) if fast else rng.integers(1, 4))):
        cls = str(rng.choice(classes, p=probs))
        same = rng.random() < 0.4
        rider = cls == 'motorcycle'
        if same:
            speeds = (11.0, 15.0) if fast else (3.0, SLOW_MAX_SPEED)
            placer.add(
                mover(cls, speeds, True, FAST_LANE, (-45.0, 10.0), rider))
        else:
            speeds = (8.0, 15.0) if fast else (3.0, SLOW_MAX_SPEED)
            lane = EGO_LANE if rng.random() < 0.5 else FAST_LANE
            placer.add(mover(cls, speeds, False, lane, (15.0, 90.0), rider))
    # Cyclists at the right edge of the outer lane.
    for _ in range(int(rng.integers(0, 3))):
        placer.add(
            mover('bicycle', (3.5, 6.5),
                  rng.random() < 0.5, FAST_LANE + 0.9, (-30.0, 40.0), True))
    # Pedestrians on both sidewalks, and crossing at the zebras.
    for side in (-1.0, 1.0):
        for _ in range(int(rng.integers(2, 5))):
            a = rng.uniform(lo + 60.0, hi - 60.0)
            if not _clear_of_junction(a, 0.0, 2.0):
                continue
            lat = ROAD_HALF_WIDTH + rng.uniform(1.6, 3.2)
            actor = _kerbside(rng, 'pedestrian', line, a, side, lat)
            if rng.random() < 0.3:
                actor.yaw = float(rng.uniform(-np.pi, np.pi))
            else:
                heading = direction * rng.choice([-1.0, 1.0])
                actor.yaw = _heading_yaw(heading)
                actor.velocity = rng.uniform(0.9, 1.7) * heading
            placer.add(actor)
        if rng.random() < 0.6:
            node = BLOCK_PITCH * np.round(rng.uniform(lo, hi) / BLOCK_PITCH)
            a = node + rng.choice([-1.0, 1.0]) * (ROAD_HALF_WIDTH + 2.0)
            speed = rng.uniform(1.0, 1.6)
            heading = -side * _left(direction)
            tc = float(rng.choice(t))  # at the road's centre line then
            centre = origin + a * direction
            actor = _make(rng, 'pedestrian', centre - speed * heading * tc,
                          _heading_yaw(heading), speed * heading)
            placer.add(actor)
    # A mixed scene's fast movers: oncoming, each timed so that its span of
    # annotated keyframes starts or ends with the scene's window; the
    # placer keeps those that leave at most one outside the window.
    if traffic == 'mixed':
        window = np.nonzero(placer.window)[0]
        for _ in range(16):
            cls = str(rng.choice(classes, p=probs))
            lane = EGO_LANE if rng.random() < 0.5 else FAST_LANE
            actor = mover(cls, (11.0, 15.0), False, lane, (-5.0, 5.0),
                          cls == 'motorcycle')
            at_end = rng.random() < 0.5
            for _ in range(6):
                span = annotated_keyframes(actor, placer.key_t, placer.key_xy)
                k, goal = (span[-1], window[-1]) if at_end else (span[0],
                                                                 window[0])
                if k == goal:
                    break
                # Later by dt: the span moves by a fraction of dt.
                dt = placer.key_t[goal] - placer.key_t[k]
                actor.start = actor.start - actor.velocity * dt
            else:
                continue
            placer.add(actor)


def _spawn_actors(rng: np.random.Generator, ego: EgoPath, duration: float,
                  traffic: str, key_t: np.ndarray) -> List[Actor]:
    """Objects of every class around the ego route (see the module doc)."""
    window = None
    if traffic == 'mixed':
        n = max(1, int(round(rng.uniform(0.4, 0.6) * len(key_t))))
        start = int(rng.integers(0, len(key_t) - n + 1))
        window = np.zeros(len(key_t), bool)
        window[start:start + n] = True
    placer = _Placer(ego, duration, key_t, window)
    _guaranteed(rng, placer)
    for axis, index in _road_lines(placer.ego_xy):
        _populate_road(rng, placer, axis, index, traffic)
    for i, actor in enumerate(placer.kept):
        actor.index = i + 1
    return placer.kept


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


def build_world(seed: int,
                scene_index: int,
                duration: float,
                traffic: str = 'busy',
                key_times: Optional[Sequence[float]] = None) -> World:
    """Build the world of one scene, a pure function of its arguments.

    Args:
        seed (int): dataset seed.
        scene_index (int): index of the scene in the dataset.
        duration (float): scene length in seconds (the ego path covers it).
        traffic (str): one of :data:`TRAFFIC` (see the module doc).
            Defaults to 'busy'.
        key_times (Sequence[float], optional): keyframe times (s), where
            annotations are made. Defaults to every 0.5 s from 0.

    Returns:
        World: scenery, actors and ego path.
    """
    if traffic not in TRAFFIC:
        raise ValueError(f'traffic must be one of {TRAFFIC}, got {traffic}')
    key_t = np.arange(0.0, duration + 1e-9, 0.5) if key_times is None \
        else np.asarray(key_times, dtype=np.float64)
    rng = np.random.default_rng([seed, scene_index])
    cruise = rng.uniform(8.0, 11.0)
    turn_speed = rng.uniform(4.0, 5.5)
    xy, yaw, curved = _build_route(rng, cruise * duration + 60.0)
    ego = EgoPath(xy, yaw, curved, cruise, turn_speed)
    if ego.duration < duration:
        raise RuntimeError('ego path shorter than the scene')
    route = ego.pose(np.linspace(0.0, duration, 50))['xy']
    static = _spawn_static(rng, route)
    actors = _spawn_actors(rng, ego, duration, traffic, key_t)
    return World(
        static=static,
        actors=actors,
        ego=ego,
        duration=duration,
        seed=int(rng.integers(1, 2**31 - 1)),
        traffic=traffic)
