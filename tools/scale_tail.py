"""Where the scale-aware error sits: per camera and the worst images.

    python tools/test.py CONFIG CKPT \
        --cfg-options test_evaluator.per_image_file=W/per_image.csv
    python tools/scale_tail.py W/per_image.csv [--gt dense] [--worst 10]

Reads the per-image rows that ``SurroundDepthMetric(per_image_file=...)``
writes and prints, per camera, the mean Abs Rel under both protocols, the
median-scaling factor ``median(gt) / median(pred)`` (below 1: the model
over-estimates) as min / median / max, and the median GT depth; then the
images with the largest scale-aware Abs Rel (docs/evaluation.md).
"""
import argparse
import csv
import statistics
import sys
from collections import defaultdict
from typing import Dict, List


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('csv', help='per_image_file of SurroundDepthMetric')
    parser.add_argument(
        '--gt',
        default=None,
        help="GT kind to read, 'lidar' or 'dense' (default: dense where the "
        'file has it, else lidar)')
    parser.add_argument(
        '--worst', type=int, default=10, help='worst images to list')
    return parser.parse_args(argv)


def load_rows(path: str, gt=None) -> List[dict]:
    """The rows of one GT kind, numbers as floats."""
    try:
        with open(path, newline='') as f:
            rows = list(csv.DictReader(f))
    except OSError as err:
        raise SystemExit(f'error: cannot read {path}: {err}')
    if not rows:
        raise SystemExit(f'error: {path} has no rows')
    missing = {'token', 'camera', 'gt', 'median_ratio', 'abs_rel_scale_aware'
               } - set(rows[0])
    if missing:
        raise SystemExit(f'error: {path} lacks the columns '
                         f'{sorted(missing)} of a per_image_file')
    kinds = {r['gt'] for r in rows}
    gt = gt or ('dense' if 'dense' in kinds else 'lidar')
    if gt not in kinds:
        raise SystemExit(f'error: {path} has no rows of gt={gt!r} (has '
                         f'{sorted(kinds)})')
    out = []
    for r in rows:
        if r['gt'] != gt:
            continue
        out.append(
            dict(
                r, **{
                    k: float(r[k])
                    for k in ('gt_median', 'pred_median', 'median_ratio',
                              'abs_rel_median', 'abs_rel_scale_aware')
                }))
    return out


def per_camera(rows: List[dict]) -> Dict[str, dict]:
    """Per camera: image count, mean Abs Rel of both protocols, the
    factor's min / median / max and the median GT depth."""
    cams = defaultdict(list)
    for r in rows:
        cams[r['camera']].append(r)
    table = {}
    for cam, rs in cams.items():
        ratio = [r['median_ratio'] for r in rs]
        table[cam] = dict(
            images=len(rs),
            abs_rel=statistics.fmean(r['abs_rel_median'] for r in rs),
            scale_aware=statistics.fmean(r['abs_rel_scale_aware'] for r in rs),
            ratio_min=min(ratio),
            ratio_median=statistics.median(ratio),
            ratio_max=max(ratio),
            gt_median=statistics.median(r['gt_median'] for r in rs))
    return table


def report(rows: List[dict], worst: int) -> str:
    lines = [
        '| camera | images | Abs Rel | scale-aware | median(gt) / '
        'median(pred): min / median / max | GT median (m) |',
        '|---|---|---|---|---|---|'
    ]
    for cam, c in per_camera(rows).items():
        lines.append(f'| {cam} | {c["images"]} | {c["abs_rel"]:.3f} | '
                     f'{c["scale_aware"]:.3f} | {c["ratio_min"]:.2f} / '
                     f'{c["ratio_median"]:.2f} / {c["ratio_max"]:.2f} | '
                     f'{c["gt_median"]:.1f} |')
    lines += [
        '', f'the {worst} images with the largest scale-aware Abs Rel:', '',
        '| sample | camera | scale-aware | Abs Rel | factor | GT median (m) '
        '| predicted median (m) |', '|---|---|---|---|---|---|---|'
    ]
    for r in sorted(rows, key=lambda r: -r['abs_rel_scale_aware'])[:worst]:
        lines.append(f'| {r["token"]} | {r["camera"]} | '
                     f'{r["abs_rel_scale_aware"]:.3f} | '
                     f'{r["abs_rel_median"]:.3f} | {r["median_ratio"]:.3f} | '
                     f'{r["gt_median"]:.1f} | {r["pred_median"]:.1f} |')
    return '\n'.join(lines)


def main(argv=None) -> None:
    args = parse_args(argv)
    print(report(load_rows(args.csv, args.gt), args.worst))


if __name__ == '__main__':
    sys.exit(main())
