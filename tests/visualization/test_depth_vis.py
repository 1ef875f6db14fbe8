"""Colour maps, colour bars, mosaics and the BEV picture."""
import cv2
import numpy as np
import pytest

from projects.bevscope.visualization import (NUSCENES_LAYOUT, bev_image,
                                             camera_grid, colour_table,
                                             colourise_depth, depth_bar,
                                             depth_panel, depth_to_unit,
                                             error_mosaic, surround_mosaic)
from projects.bevscope.visualization.depth_vis import (BEV_COLOURS, add_title,
                                                       colour_bar, wrap_text)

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


def test_mosaic_true_depth_block_under_the_prediction():
    n, h, w = len(CAMS), 24, 40
    images = np.zeros((n, h, w, 3), np.uint8)
    depths = np.full((n, h, w), 5.0, np.float32)
    gt = np.zeros((n, h, w), np.float32)
    for i in range(n):
        gt[i, h // 2:] = 3.0 + 10 * i  # upper half: no depth (sky)
    plain = surround_mosaic(images, depths, CAMS, (2.0, 80.0))
    mosaic = surround_mosaic(images, depths, CAMS, (2.0, 80.0), gt_depths=gt)
    assert mosaic.shape == (plain.shape[0] + 2 * h, ) + plain.shape[1:]
    assert (mosaic[:4 * h, :3 * w] == plain[:, :3 * w]).all()
    for r, row in enumerate(NUSCENES_LAYOUT):
        for c, cam in enumerate(row):
            i = CAMS.index(cam)
            y, x = (4 + r) * h + h - 1, c * w + w - 1
            expect = colourise_depth(gt[i, -1:, -1:], (2.0, 80.0))[0, 0]
            assert (mosaic[y, x] == expect).all(), cam
            assert (mosaic[(4 + r) * h + h // 2 - 1, x] == 0).all(), cam
    with pytest.raises(ValueError, match='gt_depths must be'):
        surround_mosaic(images, depths, CAMS, (2.0, 80.0), gt_depths=gt[:5])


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
    assert img.shape[1] == size and img.shape[0] > size  # + the legend
    centre = size // 2
    # forward (x) is up, left (y) is left
    assert (img[centre - 50, centre] == (255, 0, 0)).all()
    assert (img[centre, centre - 50] == (0, 0, 255)).all()
    # the ego vehicle is drawn at the centre, a box behind on the right
    assert (img[centre, centre] != img[5, 5]).any()
    box_pixels = img[centre + 40:centre + 60, centre + 45:centre + 55]
    assert (box_pixels[..., 1] > 200).any()  # green outline


def text_width(line, scale):
    thick = max(1, int(round(scale * 2))) + 2  # put_label's outline
    return cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0]


def test_titles_wrap_to_the_width_and_keep_every_word():
    title = ('scene-0103  keyframe 8  checkpoint demo/epoch_5.pth\n'
             'sample 23a9b3791c1e716224b8712521482177')
    for width in (200, 320, 540, 2000):
        lines = wrap_text(title, width, 0.5)
        assert all(text_width(line, 0.5) <= width for line in lines)
        # every character, in order; breaks only drop spaces
        assert ''.join(''.join(lines).split()) == ''.join(title.split())
        assert all(line == line.strip() for line in lines)
        assert len(lines) >= 2  # the explicit line break
    assert len(wrap_text(title, 200, 0.5)) > len(wrap_text(title, 540, 0.5))
    # a word longer than the line is cut, not left to run off the edge
    long = wrap_text('x' * 80, 100, 0.5)
    assert len(long) > 1 and ''.join(long) == 'x' * 80
    assert all(text_width(line, 0.5) <= 100 for line in long)


def test_a_title_band_grows_and_nothing_reaches_the_right_edge():
    img = np.full((100, 300, 3), 128, np.uint8)
    assert add_title(img, '') is img
    one = add_title(img, 'scene-0103 keyframe 8')
    many = add_title(img, ' '.join(['word'] * 60))
    assert one.shape[1] == many.shape[1] == 300
    assert 100 < one.shape[0] < many.shape[0]
    assert (many[-100:] == img).all()  # the picture below, unchanged
    band = many[:-100]
    assert band[:, :150].any()  # text is drawn
    assert not band[:, -3:].any()  # and stops before the right edge


def test_mosaic_title_is_a_band_above_the_same_mosaic():
    n, h, w = len(CAMS), 24, 40
    images = np.full((n, h, w, 3), 90, np.uint8)
    depths = np.full((n, h, w), 10.0, np.float32)
    plain = surround_mosaic(images, depths, CAMS, (2.0, 80.0))
    titled = surround_mosaic(
        images, depths, CAMS, (2.0, 80.0), title='scene-0103 keyframe 3')
    band = titled.shape[0] - plain.shape[0]
    assert band > 0 and (titled[band:] == plain).all()
    assert titled[:band].any()


def test_colour_bar_title_is_written_above_the_strip():
    ticks = [(1.0, '0.5'), (0.0, '0')]
    plain = colour_bar(200, ticks, 'turbo')
    titled = colour_bar(200, ticks, 'turbo', title='Abs Rel')
    lut = colour_table('turbo').astype(int)

    def first_strip_row(bar):
        col = bar[:, 4:12].astype(int)  # inside the colour strip
        hit = (np.abs(col - lut[-1]).max(-1) <= 2).any(1)
        return int(np.flatnonzero(hit)[0])

    top = first_strip_row(titled)
    assert top > first_strip_row(plain)
    assert (titled[:top].min(-1) > 200).any()  # white title text above
    assert titled.shape[1] > plain.shape[1]  # 'Abs Rel' is wider than '0.5'


def test_error_mosaic_bar_is_labelled_with_the_error():
    n, h, w = len(CAMS), 60, 80
    images = np.full((n, h, w, 3), 200, np.uint8)
    points = [np.array([[20.0, 40.0]])] * n
    errors = [np.array([0.1])] * n
    out = error_mosaic(images, points, errors, CAMS, max_error=0.5)
    ticks = [(v / 0.5, f'{v:g}') for v in np.linspace(0, 0.5, 6)][::-1]
    bar = colour_bar(2 * h, ticks, 'turbo', title='Abs Rel')
    assert (out[:, 3 * w:] == bar).all()
    titled = error_mosaic(
        images, points, errors, CAMS, max_error=0.5, title='Abs Rel at ...')
    assert titled.shape[0] > out.shape[0]


def colour_pixels(img, rgb, tol=0):
    return (np.abs(img.astype(int) - rgb).max(-1) <= tol).sum()


def test_bev_legend_rings_and_bright_points():
    extent, ppm = 40.0, 10.0
    size = int(2 * extent * ppm)
    box = np.array([[[12.0, -9.0], [12.0, -11.0], [8.0, -11.0], [8.0, -9.0]]])
    dark = np.array([[15.0, 15.0, 0.0]]), np.array([[40, 40, 40]], np.uint8)
    with_boxes = bev_image(*dark, extent, ppm, boxes=box)
    no_boxes = bev_image(*dark, extent, ppm, boxes=None)
    # the legend is a band under the picture: swatches of the ego, the box
    # and the box front colours, the rings'; none of the boxes' without
    # annotations
    for name in ('ego', 'ego_front', 'box', 'box_front', 'ring'):
        assert colour_pixels(with_boxes[size:], BEV_COLOURS[name]) > 5, name
    assert colour_pixels(no_boxes[size:], BEV_COLOURS['box']) == 0
    assert colour_pixels(no_boxes[size:], BEV_COLOURS['ego']) > 5
    assert (with_boxes[:size] != no_boxes[:size]).any()  # the box itself
    # range rings every 10 m, labelled on the upper-right diagonal: bright
    # label pixels next to the 20 m ring, where no point is
    centre = size // 2
    r = int(round(20 / np.sqrt(2) * ppm))
    near_label = no_boxes[centre - r - 20:centre - r + 2,
                          centre + r:centre + r + 50]
    assert (near_label.min(-1) > 150).sum() > 10
    # the dark point is drawn brighter and as a square of point_size
    u = v = int(np.floor((extent - 15.0) * ppm))
    point = no_boxes[v:v + 2, u:u + 2].astype(int)
    assert (point == point[0, 0]).all() and point[0, 0, 0] > 40 + 30
    one = bev_image(*dark, extent, ppm, point_size=1, gamma=1.0)
    assert (one[v, u] == 40).all() and (one[v + 1, u + 1] == 24).all()
    # a title goes above: the picture moves down by the band
    titled = bev_image(*dark, extent, ppm, title='scene-0103 keyframe 3')
    band = titled.shape[0] - no_boxes.shape[0]
    assert band > 0 and (titled[band:] == no_boxes).all()
