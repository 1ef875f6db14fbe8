"""Projection of LiDAR points and 3D boxes by the info-file converter."""
import numpy as np

from projects.bevscope.datasets.converters.nuscenes_converter import (
    project_boxes, project_points)

# camera frame = source frame; f = 100, principal point (80, 45), 160x90
K = np.array([[100.0, 0, 80, 0], [0, 100.0, 45, 0], [0, 0, 1, 0], [0, 0, 0,
                                                                   1]])


def test_project_points_pixels_nearest_and_bounds():
    points = np.array([
        [0.0, 0.0, 10.0],  # principal point
        [0.001, 0.0, 5.0],  # same pixel, nearer: kept instead
        [1.0, 0.5, 10.0],  # (90, 50)
        [0.0, 0.0, -3.0],  # behind
        [10.0, 0.0, 10.0],  # u = 180, outside
        [-0.8049, 0.0, 1.0],  # u = -0.49: inside (pixel 0)
    ])
    out = project_points(points, K, height=90, width=160, min_depth=0.1)
    assert out.dtype == np.float32 and out.shape == (3, 3)
    by_pixel = {(round(u), round(v)): d for u, v, d in out}
    assert by_pixel == {(80, 45): 5.0, (90, 50): 10.0, (0, 45): 1.0}
    np.testing.assert_allclose(out[out[:, 2] == 10.0, :2], [[90, 50]])


def box(centre, size):
    """(1, 8, 3) axis-aligned box corners."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                      for sz in (-1, 1)])
    return (np.asarray(centre) + signs * np.asarray(size) / 2)[None]


def test_project_boxes_in_front_straddling_and_behind():
    corners = np.concatenate([
        box([0, 0, 10], [2, 2, 2]),  # in front
        box([0, 0, 0.5], [1, 1, 4]),  # through the near plane
        box([0, 0, -5], [1, 1, 1]),  # behind
        box([40, 0, 10], [1, 1, 1]),  # right of the image
    ])
    boxes, idx = project_boxes(corners, K, height=90, width=160, near=0.1)
    assert idx.tolist() == [0, 1]
    # nearest face z = 9: +-1 m -> +-100/9 px around the principal point
    np.testing.assert_allclose(
        boxes[0], [80 - 100 / 9, 45 - 100 / 9, 80 + 100 / 9, 45 + 100 / 9],
        atol=1e-4)
    # the camera is inside the box's footprint: it fills the image
    np.testing.assert_allclose(boxes[1], [0, 0, 159, 89])
    empty, none = project_boxes(np.zeros((0, 8, 3)), K, 90, 160)
    assert empty.shape == (0, 4) and none.shape == (0, )
