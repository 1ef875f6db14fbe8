"""Pictures of surround-view depth: colour maps, colour bars, mosaics, BEV.

Pure numpy / OpenCV functions on RGB ``uint8`` images, shared by
``tools/infer.py`` and :class:`SurroundDepthVisHook`. Depth is coloured by
its inverse (disparity) over a fixed metric range, so that one colour means
one distance in every camera, frame and model; the colour bar beside it is
labelled in metres. Colour maps are matplotlib's (a dependency of
mmengine).
"""
import functools
import re
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np

#: The nuScenes camera layout of a surround mosaic, as seen from the car.
NUSCENES_LAYOUT = (('CAM_FRONT_LEFT', 'CAM_FRONT', 'CAM_FRONT_RIGHT'),
                   ('CAM_BACK_LEFT', 'CAM_BACK', 'CAM_BACK_RIGHT'))
#: Distances the depth colour bar may label, metres.
DEPTH_TICKS = (0.5, 1, 2, 3, 5, 10, 20, 30, 50, 80, 100, 150, 200)
#: nuScenes' ego vehicle (Renault Zoe), length x width in metres.
EGO_SIZE = (4.08, 1.73)

Tick = Tuple[float, str]  # position in [0, 1] along the bar, label


@functools.lru_cache(maxsize=None)
def colour_table(name: str) -> np.ndarray:
    """The 256-entry RGB table of a matplotlib colour map.

    Args:
        name (str): A matplotlib colour map, e.g. ``'magma'``, ``'turbo'``.

    Returns:
        np.ndarray: (256, 3) uint8, entry 0 for the value 0.

    Raises:
        ValueError: Unknown colour map.
    """
    from matplotlib import colormaps
    if name not in colormaps:
        raise ValueError(f'unknown colour map "{name}"; use a matplotlib '
                         f'one such as magma, inferno, turbo or viridis')
    rgba = colormaps[name](np.linspace(0.0, 1.0, 256))
    return np.round(rgba[:, :3] * 255).astype(np.uint8)


def _check_range(depth_range: Sequence[float]) -> Tuple[float, float]:
    """``(near, far)`` as floats, with ``0 < near < far``."""
    near, far = (float(v) for v in depth_range)
    if not 0 < near < far:
        raise ValueError(f'depth range must be 0 < near < far, got '
                         f'{tuple(depth_range)}')
    return near, far


def depth_to_unit(depth: np.ndarray,
                  depth_range: Sequence[float]) -> np.ndarray:
    """Inverse depth mapped linearly to [0, 1] over a fixed range.

    ``u = (1 / d - 1 / far) / (1 / near - 1 / far)`` with ``d`` clipped to
    ``[near, far]``: 1 at ``near``, 0 at ``far`` and beyond.

    Args:
        depth (np.ndarray): (...) depth in metres; values <= 0 or not finite
            mean "no depth".
        depth_range (Sequence[float]): ``(near, far)`` in metres.

    Returns:
        np.ndarray: (...) float32 in [0, 1], NaN where there is no depth.
    """
    near, far = _check_range(depth_range)
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    clipped = np.clip(np.where(valid, depth, far), near, far)
    unit = (1.0 / clipped - 1.0 / far) / (1.0 / near - 1.0 / far)
    return np.where(valid, unit, np.nan).astype(np.float32)


def colourise(unit: np.ndarray,
              cmap: str = 'magma',
              invalid: Sequence[int] = (0, 0, 0)) -> np.ndarray:
    """Colour values in [0, 1] with a colour map.

    Args:
        unit (np.ndarray): (...) values in [0, 1]; NaN is ``invalid``.
        cmap (str): Matplotlib colour map. Defaults to 'magma'.
        invalid (Sequence[int]): RGB of NaN. Defaults to black.

    Returns:
        np.ndarray: (..., 3) uint8 RGB.
    """
    unit = np.asarray(unit, dtype=np.float32)
    nan = ~np.isfinite(unit)
    index = np.round(np.clip(np.where(nan, 0, unit), 0, 1) * 255)
    rgb = colour_table(cmap)[index.astype(np.int64)]
    rgb[nan] = invalid
    return rgb


def colourise_depth(depth: np.ndarray,
                    depth_range: Sequence[float],
                    cmap: str = 'magma') -> np.ndarray:
    """Depth map in colour: the colour map on inverse depth (near bright).

    Args:
        depth (np.ndarray): (H, W) depth in metres (<= 0: no depth, black).
        depth_range (Sequence[float]): ``(near, far)`` metres of the
            colour map's ends.
        cmap (str): Matplotlib colour map. Defaults to 'magma'.

    Returns:
        np.ndarray: (H, W, 3) uint8 RGB.
    """
    return colourise(depth_to_unit(depth, depth_range), cmap)


def _font_scale(height: int) -> float:
    """OpenCV font scale for labels on a picture ``height`` pixels tall."""
    return float(np.clip(height / 320.0, 0.3, 0.8))


def put_label(img: np.ndarray,
              text: str,
              origin: Tuple[int, int],
              scale: float,
              colour: Sequence[int] = (255, 255, 255)) -> None:
    """Write ``text`` in place, outlined in black so it reads on any image.

    Args:
        img (np.ndarray): (H, W, 3) uint8 RGB, modified in place.
        text (str): The label.
        origin (tuple[int, int]): Bottom-left corner (x, y) of the text.
        scale (float): OpenCV font scale.
        colour (Sequence[int]): RGB of the text. Defaults to white.
    """
    font = cv2.FONT_HERSHEY_SIMPLEX
    thick = max(1, int(round(scale * 2)))
    cv2.putText(img, text, origin, font, scale, (0, 0, 0), thick + 2,
                cv2.LINE_AA)
    cv2.putText(img, text, origin, font, scale, tuple(int(c) for c in colour),
                thick, cv2.LINE_AA)


def colour_bar(height: int,
               ticks: Sequence[Tick],
               cmap: str,
               title: str = '',
               bar_width: Optional[int] = None) -> np.ndarray:
    """A vertical colour bar, value 1 at the top, with labelled ticks.

    Ticks closer than a text height to one already placed are left out;
    the first and last given are always placed.

    Args:
        height (int): Height in pixels.
        ticks (Sequence[tuple[float, str]]): ``(position, label)``, the
            position in [0, 1] along the bar (the colour map's argument).
        cmap (str): Matplotlib colour map.
        title (str): Written at the top (e.g. the unit). Defaults to ''.
        bar_width (int, optional): Width of the colour strip. Defaults to
            ``max(6, height // 16)``.

    Returns:
        np.ndarray: (height, W, 3) uint8 RGB on black, W fitting the labels.
    """
    scale = _font_scale(height)
    font = cv2.FONT_HERSHEY_SIMPLEX
    text_h = cv2.getTextSize('0', font, scale, 1)[0][1]
    bar_width = bar_width or max(6, height // 16)
    margin = min(text_h // 2 + 2, height // 8)
    if height < 5 * (text_h + 4):  # too small for a title line
        title = ''
    # below the title, with room for the top tick's label (centred on it)
    top = margin + (text_h + text_h // 2 + 6 if title else 0)
    span = height - top - margin - 1
    if span < 1:
        top, span = 0, height - 1
    labels = [label for _, label in ticks] + [title]
    text_w = max(cv2.getTextSize(t, font, scale, 1)[0][0] for t in labels)
    width = bar_width + text_w + 3 * margin
    bar = np.zeros((height, width, 3), np.uint8)
    values = np.linspace(1.0, 0.0, span + 1)
    strip = colourise(values, cmap)[:, None]
    bar[top:top + span + 1, margin:margin + bar_width] = strip
    if title:
        put_label(bar, title, (margin, margin + text_h), scale)
    order = list(ticks)
    if len(order) > 2:
        order = [order[0], order[-1]] + order[1:-1]
    placed: List[int] = []
    for position, label in order:
        y = top + int(round((1.0 - float(position)) * span))
        if any(abs(y - p) < text_h + 2 for p in placed):
            continue
        placed.append(y)
        x = margin + bar_width
        cv2.line(bar, (x, y), (x + margin // 2 + 1, y), (255, 255, 255), 1)
        put_label(bar, label, (x + margin, y + text_h // 2), scale)
    return bar


def depth_ticks(depth_range: Sequence[float]) -> List[Tick]:
    """Colour-bar ticks in metres for :func:`colourise_depth`.

    Args:
        depth_range (Sequence[float]): ``(near, far)`` in metres.

    Returns:
        list[tuple[float, str]]: Near first; the ends and the round
        distances of :data:`DEPTH_TICKS` between them.
    """
    near, far = _check_range(depth_range)
    values = [near] + [t for t in DEPTH_TICKS if near < t < far] + [far]
    units = depth_to_unit(np.asarray(values), depth_range)
    return [(float(u), f'{v:g}') for u, v in zip(units, values)]


def depth_bar(height: int, depth_range: Sequence[float],
              cmap: str) -> np.ndarray:
    """Colour bar of :func:`colourise_depth`, labelled in metres.

    Args:
        height (int): Height in pixels.
        depth_range (Sequence[float]): ``(near, far)`` in metres.
        cmap (str): Matplotlib colour map.

    Returns:
        np.ndarray: (height, W, 3) uint8 RGB.
    """
    return colour_bar(height, depth_ticks(depth_range), cmap, title='m')


def depth_panel(depth: np.ndarray,
                depth_range: Sequence[float],
                cmap: str = 'magma') -> np.ndarray:
    """One camera's colourised depth with its colour bar at the right.

    Args:
        depth (np.ndarray): (H, W) depth in metres.
        depth_range (Sequence[float]): ``(near, far)`` in metres.
        cmap (str): Matplotlib colour map. Defaults to 'magma'.

    Returns:
        np.ndarray: (H, W + W_bar, 3) uint8 RGB.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f'depth must be (H, W), got {depth.shape}')
    return np.concatenate([
        colourise_depth(depth, depth_range, cmap),
        depth_bar(depth.shape[0], depth_range, cmap)
    ], 1)


def camera_grid(cam_names: Sequence[str]) -> List[List[Optional[int]]]:
    """Where each camera goes in a mosaic: rows of camera indices.

    Cameras among nuScenes' six take their place in
    :data:`NUSCENES_LAYOUT` (rows without any camera are left out); any
    other rig is laid out in its own order, three per row.

    Args:
        cam_names (Sequence[str]): The N camera names.

    Returns:
        list[list[int | None]]: Rows of indices into ``cam_names``; None
        is an empty tile.
    """
    names = list(cam_names)
    if not names:
        raise ValueError('camera_grid needs at least one camera')
    known = {c for row in NUSCENES_LAYOUT for c in row}
    if set(names) <= known:
        rows = [[names.index(c) if c in names else None for c in row]
                for row in NUSCENES_LAYOUT]
        return [row for row in rows if any(i is not None for i in row)]
    cols = min(3, len(names))
    idx = list(range(len(names))) + [None] * (-len(names) % cols)
    return [idx[i:i + cols] for i in range(0, len(idx), cols)]


def tile(tiles: Sequence[np.ndarray],
         grid: List[List[Optional[int]]]) -> np.ndarray:
    """Arrange equally sized tiles in a grid (black where None).

    Args:
        tiles (Sequence[np.ndarray]): N images (H, W, 3) uint8.
        grid (list[list[int | None]]): From :func:`camera_grid`.

    Returns:
        np.ndarray: (rows * H, cols * W, 3) uint8.
    """
    shapes = {t.shape for t in tiles}
    if len(shapes) != 1:
        raise ValueError(f'tiles differ in shape: {sorted(shapes)}')
    blank = np.zeros_like(tiles[0])
    return np.concatenate([
        np.concatenate([blank if i is None else tiles[i] for i in row], 1)
        for row in grid
    ], 0)


def _labelled(imgs: Sequence[np.ndarray],
              labels: Sequence[str]) -> List[np.ndarray]:
    """Copies of the images with a label in the top-left corner."""
    out = []
    for img, label in zip(imgs, labels):
        img = np.ascontiguousarray(img, dtype=np.uint8).copy()
        scale = _font_scale(img.shape[0])
        text_h = cv2.getTextSize('A', cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][1]
        put_label(img, label, (3, text_h + 3), scale)
        out.append(img)
    return out


def _check_images(images: np.ndarray, cam_names: Sequence[str]) -> None:
    """Raise unless ``images`` is (N, H, W, 3) uint8 for N cameras."""
    if (images.ndim != 4 or images.shape[-1] != 3
            or images.shape[0] != len(cam_names)):
        raise ValueError(f'images must be (N, H, W, 3) with N = '
                         f'{len(cam_names)} cameras, got {images.shape}')


def surround_mosaic(images: np.ndarray,
                    depths: np.ndarray,
                    cam_names: Sequence[str],
                    depth_range: Sequence[float],
                    cmap: str = 'magma',
                    title: str = '',
                    gt_depths: Optional[np.ndarray] = None) -> np.ndarray:
    """The cameras in the nuScenes layout above their depth maps.

    Six nuScenes cameras give a 2x3 image block (front-left, front,
    front-right / back-left, back, back-right) over the 2x3 depth block in
    the same order, each tile labelled with its camera, and the depth
    colour bar (metres) at the right of the depth block. With
    ``gt_depths`` a third block under the prediction shows the true depth
    in the same colour scale (black where there is none), each tile
    labelled "true".

    Args:
        images (np.ndarray): (N, H, W, 3) uint8 RGB.
        depths (np.ndarray): (N, H, W) depth in metres.
        cam_names (Sequence[str]): The N camera names.
        depth_range (Sequence[float]): ``(near, far)`` of the colour map.
        cmap (str): Matplotlib colour map. Defaults to 'magma'.
        title (str): A line written above the mosaic. Defaults to ''.
        gt_depths (np.ndarray, optional): (N, H, W) true depth in metres,
            <= 0 where there is none. Defaults to None (no third block).

    Returns:
        np.ndarray: (2 or 3 blocks of rows * H [+ title], cols * W + W_bar,
        3) uint8.
    """
    images = np.asarray(images)
    depths = np.asarray(depths)
    _check_images(images, cam_names)
    if depths.shape != images.shape[:3]:
        raise ValueError(f'depths must be (N, H, W) = {images.shape[:3]}, '
                         f'got {depths.shape}')
    names = [c.replace('CAM_', '') for c in cam_names]
    grid = camera_grid(cam_names)
    top = tile(_labelled(images, names), grid)
    bottom = tile([colourise_depth(d, depth_range, cmap) for d in depths],
                  grid)
    if gt_depths is not None:
        gt_depths = np.asarray(gt_depths)
        if gt_depths.shape != depths.shape:
            raise ValueError(f'gt_depths must be (N, H, W) = {depths.shape}, '
                             f'got {gt_depths.shape}')
        true = tile(
            _labelled(
                [colourise_depth(d, depth_range, cmap) for d in gt_depths],
                ['true'] * len(names)), grid)
        bottom = np.concatenate([bottom, true], 0)
    bar = depth_bar(bottom.shape[0], depth_range, cmap)
    top = np.concatenate(
        [top, np.zeros((top.shape[0], ) + bar.shape[1:], np.uint8)], 1)
    mosaic = np.concatenate([top, np.concatenate([bottom, bar], 1)], 0)
    return add_title(mosaic, title)


def _title_scale(width: int) -> float:
    """Font scale of a title line over a picture ``width`` pixels wide."""
    return float(np.clip(width / 1100.0, 0.4, 0.8))


def _split_line(line: str, fits) -> Tuple[str, str]:
    """The longest head of ``line`` that fits, at a space if there is one."""
    cut = len(line) - 1
    while cut > 1 and not fits(line[:cut]):
        cut -= 1
    space = line.rfind(' ', 0, cut + 1)
    if space > 0 and line[:space].strip():
        return line[:space].rstrip(' '), line[space:].lstrip(' ')
    return line[:cut], line[cut:]


def wrap_text(text: str, width: int, scale: float) -> List[str]:
    """Break ``text`` into lines that fit ``width`` pixels.

    Lines break at every ``\\n``, and where a line is full: between the
    fields of the text (runs of two or more spaces) if they fit a line,
    else at a single space, else inside a word.

    Args:
        text (str): The text.
        width (int): Room for a line, pixels.
        scale (float): OpenCV font scale (thickness as :func:`put_label`).

    Returns:
        list[str]: The lines, none wider than ``width`` (but for single
        characters wider than it), none beginning or ending with a space.
    """
    font = cv2.FONT_HERSHEY_SIMPLEX
    thick = max(1, int(round(scale * 2)))

    def fits(line: str) -> bool:
        return cv2.getTextSize(line, font, scale, thick + 2)[0][0] <= width

    lines: List[str] = []
    for paragraph in text.split('\n'):
        line = ''
        for field in re.split(r'(?<=\S)(?=  +\S)', paragraph.strip(' ')):
            if line and not fits(line + field):
                lines.append(line)
                line = field.lstrip(' ')
            else:
                line += field
            while not fits(line) and len(line) > 1:
                head, line = _split_line(line, fits)
                lines.append(head)
        lines.append(line)
    return lines


def add_title(img: np.ndarray, title: str) -> np.ndarray:
    """``img`` under a black band holding ``title``, wrapped to its width.

    Args:
        img (np.ndarray): (H, W, 3) uint8 RGB.
        title (str): The text (``\\n`` starts a new line); '' returns
            ``img`` itself.

    Returns:
        np.ndarray: (H + band, W, 3) uint8 RGB; the band holds as many
        lines as :func:`wrap_text` needs to fit ``title`` into ``W``.
    """
    if not title:
        return img
    scale = _title_scale(img.shape[1])
    lines = wrap_text(title, img.shape[1] - 8, scale)
    text_h = cv2.getTextSize('Ag', cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][1]
    step = text_h + 8
    band = np.zeros((step * len(lines) + 6, img.shape[1], 3), np.uint8)
    for i, line in enumerate(lines):
        put_label(band, line, (4, 4 + text_h + i * step), scale)
    return np.concatenate([band, img], 0)


def error_mosaic(images: np.ndarray,
                 points: Sequence[np.ndarray],
                 errors: Sequence[np.ndarray],
                 cam_names: Sequence[str],
                 max_error: float = 0.5,
                 cmap: str = 'turbo',
                 title: str = '',
                 error_name: str = 'Abs Rel') -> np.ndarray:
    """Per-point errors drawn over the (dimmed, grey) camera images.

    Each tile is labelled with its camera and the mean error of its points;
    the colour bar (0 to ``max_error``, larger errors saturate), headed by
    ``error_name``, is at the right.

    Args:
        images (np.ndarray): (N, H, W, 3) uint8 RGB.
        points (Sequence[np.ndarray]): N arrays (M_i, 2) of pixel
            coordinates (u, v) in these images.
        errors (Sequence[np.ndarray]): N arrays (M_i,) of errors (e.g. Abs
            Rel) at those points.
        cam_names (Sequence[str]): The N camera names.
        max_error (float): Error at the top of the colour map. Defaults to
            0.5.
        cmap (str): Matplotlib colour map. Defaults to 'turbo'.
        title (str): A line written above the mosaic. Defaults to ''.
        error_name (str): What the errors are, at the top of the colour
            bar and in the tile labels. Defaults to 'Abs Rel'.

    Returns:
        np.ndarray: (rows * H [+ title], cols * W + W_bar, 3) uint8 RGB.
    """
    images = np.asarray(images)
    _check_images(images, cam_names)
    if len(points) != len(cam_names) or len(errors) != len(cam_names):
        raise ValueError(f'points and errors need one array per camera '
                         f'({len(cam_names)}), got {len(points)} and '
                         f'{len(errors)}')
    height, width = images.shape[1:3]
    radius = height // 200  # 0: single pixels on small images
    tiles, labels = [], []
    for img, uv, err, cam in zip(images, points, errors, cam_names):
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        err = np.asarray(err, dtype=np.float64).reshape(-1)
        if len(uv) != len(err):
            raise ValueError(f'{cam}: {len(uv)} points but {len(err)} errors')
        grey = img.astype(np.float32) @ np.array([0.299, 0.587, 0.114])
        canvas = np.repeat((0.5 * grey)[..., None], 3, 2).astype(np.uint8)
        colours = colourise(np.clip(err / max_error, 0, 1), cmap)
        order = np.argsort(err)  # the largest errors on top
        for (u, v), c in zip(np.round(uv[order]).astype(int), colours[order]):
            if 0 <= u < width and 0 <= v < height:
                cv2.circle(canvas, (int(u), int(v)), radius,
                           tuple(int(x) for x in c), -1)
        tiles.append(canvas)
        mean = f'{err.mean():.3f}' if len(err) else '-'
        labels.append(f'{cam.replace("CAM_", "")} {error_name} {mean}')
    grid = tile(_labelled(tiles, labels), camera_grid(cam_names))
    ticks = [(v / max_error, f'{v:g}')
             for v in np.linspace(0, max_error, 6)][::-1]
    bar = colour_bar(grid.shape[0], ticks, cmap, title=error_name)
    return add_title(np.concatenate([grid, bar], 1), title)


def _swatch(img: np.ndarray, kind: str, corner: Tuple[int, int], side: int,
            colour: Tuple[int, ...]) -> None:
    """Draw one legend swatch in place, top-left at ``corner``."""
    x, y = corner
    if kind == 'fill':
        cv2.rectangle(img, (x, y), (x + side, y + side), colour, -1)
    elif kind == 'outline':
        cv2.rectangle(img, (x, y), (x + side, y + side), colour, 1)
    elif kind == 'line':
        cv2.line(img, (x, y + side // 2), (x + side, y + side // 2), colour, 2)
    elif kind == 'arrow':
        cv2.arrowedLine(
            img, (x + side // 2, y + side), (x + side // 2, y),
            colour,
            2,
            tipLength=0.4)
    else:
        raise ValueError(f'unknown legend swatch kind "{kind}"')


def legend_band(entries: Sequence[Tuple[str, str, Sequence[int]]], width: int,
                scale: float) -> np.ndarray:
    """A black band of legend entries, a swatch and a label each.

    Entries go left to right and onto a new row where the band is full.

    Args:
        entries (Sequence[tuple[str, str, Sequence[int]]]): ``(kind, label,
            rgb)``, kind ``'fill'`` (a filled square), ``'outline'`` (a
            square's outline), ``'line'`` (a short thick line) or
            ``'arrow'`` (an arrow pointing up).
        width (int): Width of the band, pixels.
        scale (float): OpenCV font scale of the labels.

    Returns:
        np.ndarray: (H, width, 3) uint8 RGB, H fitting the rows.
    """
    font = cv2.FONT_HERSHEY_SIMPLEX
    text_h = cv2.getTextSize('Ag', font, scale, 1)[0][1]
    side, pad, step = text_h + 2, 6, text_h + 12
    places, x, row = [], pad, 0
    for kind, label, rgb in entries:
        need = side + pad + cv2.getTextSize(label, font, scale, 3)[0][0]
        if x > pad and x + need > width - pad:
            x, row = pad, row + 1
        places.append((x, row))
        x += need + 3 * pad
    band = np.zeros((pad + (row + 1) * step, width, 3), np.uint8)
    for (kind, label, rgb), (x, row) in zip(entries, places):
        top = pad + row * step
        _swatch(band, kind, (x, top), side, tuple(int(c) for c in rgb))
        put_label(band, label, (x + side + pad, top + side - 1), scale)
    return band


def brighten(rgb: np.ndarray, gamma: float = 0.6) -> np.ndarray:
    """Lift dark colours (``255 * (c / 255) ** gamma``), keeping black,
    white and the primaries; what is brighter stays brighter.

    Args:
        rgb (np.ndarray): (..., 3) uint8.
        gamma (float): Exponent, < 1 brightens. Defaults to 0.6.

    Returns:
        np.ndarray: (..., 3) uint8.
    """
    table = np.round(255 * (np.arange(256) / 255.0)**gamma).astype(np.uint8)
    return table[np.asarray(rgb, dtype=np.uint8)]


#: Colours of the BEV picture, RGB.
BEV_COLOURS = dict(
    ego=(230, 60, 60),
    ego_front=(255, 255, 255),
    box=(0, 255, 0),
    box_front=(255, 255, 0),
    ring=(90, 90, 90))


def bev_image(points: np.ndarray,
              colours: np.ndarray,
              extent: float = 40.0,
              pixels_per_metre: float = 10.0,
              boxes: Optional[np.ndarray] = None,
              ego_size: Sequence[float] = EGO_SIZE,
              title: str = '',
              ring_step: float = 10.0,
              point_size: int = 2,
              gamma: float = 0.6) -> np.ndarray:
    """Bird's-eye view of an ego-frame point cloud, ego vehicle and boxes.

    The ego frame is x forward, y left, z up: forward is up in the picture
    and left is left. Points are drawn lowest first so that what stands
    above the road stays visible, as squares of ``point_size`` pixels in
    their image colours lifted by :func:`brighten`; range rings every
    ``ring_step`` metres are labelled in metres. A legend band under the
    picture (:func:`legend_band`) names the ego vehicle, the rings, the
    forward direction and, where ``boxes`` is given, the box colours
    (:data:`BEV_COLOURS`).

    Args:
        points (np.ndarray): (M, 3) x, y, z in metres, ego frame.
        colours (np.ndarray): (M, 3) uint8 RGB of the points.
        extent (float): Half the side of the square shown, metres.
            Defaults to 40.0.
        pixels_per_metre (float): Resolution. Defaults to 10.0.
        boxes (np.ndarray, optional): (K, 4, 2) xy corners of annotated
            boxes in the ego frame, in order around the box, the first two
            the front edge; K may be 0. None (no annotations) leaves them
            out of the legend too. Defaults to None.
        ego_size (Sequence[float]): Ego (length, width) in metres, drawn
            centred on the origin. Defaults to nuScenes' car.
        title (str): A line written above the picture. Defaults to ''.
        ring_step (float): Metres between range rings. Defaults to 10.0.
        point_size (int): Side of a point's square, pixels. Defaults to 2.
        gamma (float): :func:`brighten`'s exponent for the point colours
            (1 keeps them). Defaults to 0.6.

    Returns:
        np.ndarray: ([title +] S + legend, S, 3) uint8 RGB, S = 2 * extent
        * pixels_per_metre (rounded): the picture is rows ``[title, title +
        S)``.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
    if len(points) != len(colours):
        raise ValueError(f'{len(points)} points but {len(colours)} colours')
    size = int(round(2 * extent * pixels_per_metre))
    canvas = np.full((size, size, 3), 24, np.uint8)
    scale = float(np.clip(size / 1600.0, 0.35, 0.6))

    def to_pixel(xy: np.ndarray) -> np.ndarray:
        return np.stack([(extent - xy[..., 1]) * pixels_per_metre,
                         (extent - xy[..., 0]) * pixels_per_metre], -1)

    centre = tuple(int(round(c)) for c in to_pixel(np.zeros(2)))
    radii = np.arange(ring_step, extent * np.sqrt(2) + 1e-6, ring_step)
    for r in radii:
        cv2.circle(canvas, centre, int(round(r * pixels_per_metre)),
                   BEV_COLOURS['ring'], 1, cv2.LINE_AA)
    order = np.argsort(points[:, 2], kind='stable')
    pix = np.floor(to_pixel(points[order, :2])).astype(np.int64)
    keep = ((pix >= 0) & (pix < size)).all(1)
    pix, cols = pix[keep], brighten(colours[order][keep], gamma)
    for dy in range(point_size):
        for dx in range(point_size):
            y = np.minimum(pix[:, 1] + dy, size - 1)
            x = np.minimum(pix[:, 0] + dx, size - 1)
            canvas[y, x] = cols
    for r in radii:  # labels over the points, on the upper-right diagonal
        at = to_pixel(np.array([r, -r]) / np.sqrt(2))
        x, y = int(round(at[0])) + 3, int(round(at[1])) - 3
        if 0 <= x < size - 40 and 12 < y < size:
            put_label(canvas, f'{r:g} m', (x, y), scale, (230, 230, 230))
    entries = [('fill', 'ego vehicle', BEV_COLOURS['ego']),
               ('line', 'ego front', BEV_COLOURS['ego_front'])]
    if boxes is not None:
        for corners in np.asarray(boxes, dtype=np.float64).reshape(-1, 4, 2):
            poly = np.round(to_pixel(corners)).astype(np.int32)
            cv2.polylines(canvas, [poly], True, BEV_COLOURS['box'], 1,
                          cv2.LINE_AA)
            cv2.line(canvas, tuple(int(v) for v in poly[0]),
                     tuple(int(v) for v in poly[1]), BEV_COLOURS['box_front'],
                     2, cv2.LINE_AA)
        entries += [('outline', 'annotated box', BEV_COLOURS['box']),
                    ('line', 'box front', BEV_COLOURS['box_front'])]
    length, width = ego_size
    ego = np.array([[length / 2, width / 2], [length / 2, -width / 2],
                    [-length / 2, -width / 2], [-length / 2, width / 2]])
    poly = np.round(to_pixel(ego)).astype(np.int32)
    cv2.fillPoly(canvas, [poly], BEV_COLOURS['ego'])
    cv2.line(canvas, tuple(int(v) for v in poly[0]),
             tuple(int(v) for v in poly[1]), BEV_COLOURS['ego_front'], 2)
    entries.append(
        ('line', f'range rings every {ring_step:g} m', BEV_COLOURS['ring']))
    entries.append(('arrow', 'forward (ego x)', (255, 255, 255)))
    band = legend_band(entries, size, max(scale, 0.4))
    return add_title(np.concatenate([canvas, band], 0), title)
