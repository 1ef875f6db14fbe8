"""The world builder: classes, sizes, traffic profiles, no collisions."""
import numpy as np
import pytest
from nuscenes.eval.detection.utils import category_to_detection_name

from projects.bevscope.synthetic.world import (CLASSES, FAST_SPEED,
                                               _rects_overlap,
                                               annotated_keyframes,
                                               build_world)

K = 16  # the default world's keyframes per scene (8 s at 2 Hz)
KEY_T = 0.1 + 0.5 * np.arange(K)
DURATION = KEY_T[-1] + 0.1
# Attributes the devkit's detection evaluation accepts per class.
VALID = {
    'vehicle': {'vehicle.moving', 'vehicle.stopped', 'vehicle.parked'},
    'cycle': {'cycle.with_rider', 'cycle.without_rider'},
    'pedestrian': {'pedestrian.moving', 'pedestrian.standing'},
}


def _fast_per_keyframe(world):
    """Annotated objects faster than FAST_SPEED per keyframe, (K,)."""
    ego_xy = world.ego.pose(KEY_T)['xy']
    count = np.zeros(K, int)
    for actor in world.actors:
        span = annotated_keyframes(actor, KEY_T, ego_xy)
        if actor.speed > FAST_SPEED and len(span) > 1:
            count[span] += 1
    return count


@pytest.fixture(scope='module')
def worlds():
    return {
        traffic:
        [build_world(seed, 3, DURATION, traffic, KEY_T) for seed in range(3)]
        for traffic in ('busy', 'quiet', 'mixed')
    }


def test_every_class_with_nuscenes_names_sizes_attributes(worlds):
    for world in sum(worlds.values(), []):
        assert {a.cls for a in world.actors} == set(CLASSES)
        for actor in world.actors:
            # The devkit maps the category back to the detection class.
            assert category_to_detection_name(actor.category) == actor.cls
            attr = actor.attribute
            if actor.cls in ('traffic_cone', 'barrier'):
                assert attr == '' and not actor.moving
            elif actor.cls in ('bicycle', 'motorcycle'):
                assert attr in VALID['cycle']
                assert (attr == 'cycle.with_rider') == actor.moving
            elif actor.cls == 'pedestrian':
                assert attr in VALID['pedestrian']
                assert attr.endswith('moving') == actor.moving
            else:
                assert attr in VALID['vehicle']
                assert (attr == 'vehicle.moving') == actor.moving
            mean = np.array(CLASSES[actor.cls].size)
            size = np.array(actor.size)
            ratio = size / mean
            # Cycles' height depends on the rider; all else within 12 %.
            check = slice(0, 2) if actor.cls in ('bicycle',
                                                 'motorcycle') else slice(3)
            assert np.all(np.abs(ratio[check] - 1) <= 0.121), actor
            # Every primitive of an object lies inside its box.
            boxes, cyls = actor.parts()
            w, length, h = actor.size
            for x, y, z0, z1, hl, hw, *_ in boxes:
                assert abs(x) + hl <= length / 2 + 1e-9
                assert abs(y) + hw <= w / 2 + 1e-9
                assert 0 <= z0 < z1 <= h + 1e-9
            for x, y, z0, z1, r, *_ in cyls:
                assert abs(x) + r <= length / 2 + 1e-9
                assert abs(y) + r <= w / 2 + 1e-9
                assert 0 <= z0 < z1 <= h + 1e-9


def test_traffic_profiles_make_dynamic_a_real_subset(worlds):
    for world in worlds['quiet']:
        assert max(a.speed for a in world.actors) <= 8.5
        assert any(a.moving for a in world.actors)
    for world in worlds['busy']:
        assert np.mean(_fast_per_keyframe(world) >= 2) >= 0.5
    for world in worlds['mixed']:
        fast = _fast_per_keyframe(world)
        dynamic = fast >= 2
        assert 1 / 3 <= dynamic.mean() <= 2 / 3, fast
        # The dynamic keyframes form one window; outside it at most one
        # fast object is annotated at a time.
        idx = np.nonzero(dynamic)[0]
        assert np.all(np.diff(idx) == 1)
        assert np.all(fast[~dynamic] <= 1)


def test_objects_never_collide(worlds):
    t = np.linspace(0.0, DURATION, 40)
    for world in worlds['busy'][:1] + worlds['mixed'][:1]:
        actors = world.actors
        for i, a in enumerate(actors):
            for b in actors[i + 1:]:
                overlap = _rects_overlap(
                    a.position(t), np.full(len(t), a.yaw),
                    np.array([a.size[1], a.size[0]]) / 2, b.position(t),
                    np.full(len(t), b.yaw),
                    np.array([b.size[1], b.size[0]]) / 2, 0.0)
                assert not overlap.any(), (a, b)


def test_unknown_traffic_is_an_error():
    with pytest.raises(ValueError, match='traffic must be one of'):
        build_world(0, 0, 2.0, 'rush-hour')
