"""Colour maps, colour bars, mosaics and the BEV picture."""
import numpy as np
import pytest

from projects.bevscope.visualization import (NUSCENES_LAYOUT, bev_image,
                                             camera_grid, colour_table,
                                             colourise_depth, depth_bar,
                                             depth_panel, depth_to_unit,
                                             error_mosaic, surround_mosaic)

CAMS = [
    'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
    'CAM_BACK_LEFT', 'CAM_BACK_RIGHT'
]


def luma(rgb):
    return np.asarray(rgb, np.float64) @ [0.299, 0.587, 0.114]


def test_inverse_depth_over_a_fixed_range():
    unit = depth_to_unit(
        np.array([1.0, 2.0, 4.0, 80.0, 200.0, 0.0]), (2.0, 80.0))
    assert unit[0] == 1 and unit[1] == 1  # nearer than near saturates
    assert unit[3] == 0 and unit[4] == 0
    assert np.isnan(unit[5])  # no depth
    # linear in 1 / d: 4 m sits at (1/4 - 1/80) / (1/2 - 1/80)
    assert unit[2] == pytest.approx((0.25 - 1 / 80) / (0.5 - 1 / 80))
    with pytest.raises(ValueError, match='near < far'):
        depth_to_unit(np.ones(2), (5.0, 2.0))


def test_near_is_bright_and_the_range_is_fixed():
    depth = np.array([[3.0, 10.0, 60.0]])
    rgb = colourise_depth(depth, (2.0, 80.0))
    assert luma(rgb[0, 0]) > luma(rgb[0, 1]) > luma(rgb[0, 2])
    # the same depth gets the same colour whatever else is in the image
    other = colourise_depth(np.array([[10.0, 10.0, 10.0]]), (2.0, 80.0))
    assert (other[0, 0] == rgb[0, 1]).all()
    with pytest.raises(ValueError, match='unknown colour map'):
        colour_table('no-such-map')


def test_colour_bar_runs_from_near_to_far():
    bar = depth_bar(200, (2.0, 80.0), 'magma')
    assert bar.shape[0] == 200 and bar.shape[1] > 20
    column = np.flatnonzero(bar[100].any(1))[0] + 1  # the colour strip
    strip = bar[:, column].astype(int)
    lut = colour_table('magma').astype(int)

    def rows_of(colour):
        return np.flatnonzero(np.abs(strip - colour).max(1) <= 2)

    # near (the map's top colour) above, far (its bottom colour) below
    near, far = rows_of(lut[-1]), rows_of(lut[0])
    assert len(near) and len(far) and near.max() < far.min()
    between = luma(strip[near.max():far.min() + 1])
    assert (np.diff(between) <= 1).all()
    panel = depth_panel(np.full((40, 60), 5.0), (2.0, 80.0))
    assert panel.shape[0] == 40 and panel.shape[1] > 60


def test_nuscenes_layout():
    grid = camera_grid(CAMS)
    names = [[CAMS[i] for i in row] for row in grid]
    assert names == [list(row) for row in NUSCENES_LAYOUT]
    assert camera_grid(['CAM_FRONT', 'CAM_BACK']) == [[None, 0, None],
                                                      [None, 1, None]]
    # any other rig: its own order, three per row
    assert camera_grid(list('abcd')) == [[0, 1, 2], [3, None, None]]


def test_mosaic_puts_each_camera_in_its_place():
    n, h, w = len(CAMS), 24, 40
    images = np.zeros((n, h, w, 3), np.uint8)
    depths = np.zeros((n, h, w), np.float32)
    for i in range(n):
        images[i] = (40 * i, 255 - 40 * i, 7 * i)  # one colour per camera
        depths[i] = 3.0 + 10 * i
    mosaic = surround_mosaic(images, depths, CAMS, (2.0, 80.0))
    assert mosaic.shape[0] == 4 * h and mosaic.shape[1] > 3 * w
    for r, row in enumerate(NUSCENES_LAYOUT):
        for c, cam in enumerate(row):
            i = CAMS.index(cam)
            # bottom-right pixel of the tile: away from the label
            assert (mosaic[r * h + h - 1, c * w + w - 1] == images[i, 0,
                                                                   0]).all()
            expect = colourise_depth(depths[i, :1, :1], (2.0, 80.0))[0, 0]
            got = mosaic[(2 + r) * h + h - 1, c * w + w - 1]
            assert (got == expect).all(), cam
    with pytest.raises(ValueError, match='N = 6 cameras'):
        surround_mosaic(images[:5], depths[:5], CAMS, (2.0, 80.0))


def test_error_mosaic_colours_points_by_error():
    n, h, w = len(CAMS), 60, 80
    images = np.full((n, h, w, 3), 200, np.uint8)
    points = [np.array([[20.0, 40.0], [60.0, 40.0]])] * n
    errors = [np.array([0.0, 0.5])] * n
    out = error_mosaic(images, points, errors, CAMS, max_error=0.5)
    assert out.shape[0] == 2 * h and out.shape[1] > 3 * w
    lut = colour_table('turbo')
    front = 1  # CAM_FRONT is the middle tile of the first row
    assert (out[40, front * w + 20] == lut[0]).all()
    assert (out[40, front * w + 60] == lut[-1]).all()
    # the image is dimmed to grey beneath
    assert (out[h - 2, front * w + 5] == int(0.5 * 200)).all()


def test_bev_orientation_ego_and_boxes():
    extent, ppm = 20.0, 5.0
    points = np.array([[10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    colours = np.array([[255, 0, 0], [0, 0, 255]], np.uint8)
    box = np.array([[[-8.0, -9.0], [-8.0, -11.0], [-12.0, -11.0],
                     [-12.0, -9.0]]])
    img = bev_image(points, colours, extent, ppm, boxes=box)
    size = int(2 * extent * ppm)
    assert img.shape == (size, size, 3)
    centre = size // 2
    # forward (x) is up, left (y) is left
    assert (img[centre - 50, centre] == (255, 0, 0)).all()
    assert (img[centre, centre - 50] == (0, 0, 255)).all()
    # the ego vehicle is drawn at the centre, a box behind on the right
    assert (img[centre, centre] != img[5, 5]).any()
    box_pixels = img[centre + 40:centre + 60, centre + 45:centre + 55]
    assert (box_pixels[..., 1] > 200).any()  # green outline
