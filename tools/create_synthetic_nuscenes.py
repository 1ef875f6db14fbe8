"""Write a synthetic surround-view dataset in the nuScenes v1.0 format.

    python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
    python tools/create_synthetic_nuscenes.py --out /tmp/tiny --scenes 2 \\
        --seconds 3 --scale 0.1 --workers 2
    python tools/create_synthetic_nuscenes.py --out /tmp/clean --clean
    python tools/create_synthetic_nuscenes.py --scenes 5 --val-scenes 2 \
        --out data/nuscenes-synthetic-2val  # the default + a second val scene

The output loads with ``NuScenes(version='v1.0-mini', dataroot=OUT)`` and
holds dense true depth and instance masks beside the nuScenes files (see
``projects/bevscope/synthetic/writer.py`` for the layout).
"""
import argparse
import os.path as osp
import sys
import time
from typing import Callable, List, Optional, Tuple

sys.path.insert(0, osp.dirname(osp.dirname(osp.abspath(__file__))))

from projects.bevscope.synthetic import SyntheticConfig, generate  # noqa: E402


def _positive(kind: Callable) -> Callable:
    """An argparse type: ``kind`` of the text, which must be > 0."""

    def parse(text: str) -> float:
        value = kind(text)
        if value <= 0:
            raise argparse.ArgumentTypeError(f'must be positive, got {text}')
        return value

    return parse


def parse_args(
    argv: Optional[List[str]] = None
) -> Tuple[argparse.ArgumentParser, argparse.Namespace]:
    """The parser and the parsed command line."""
    defaults = SyntheticConfig()
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument(
        '--out', required=True, help='output folder (the nuScenes dataroot)')
    parser.add_argument(
        '--scenes',
        type=_positive(int),
        default=defaults.scenes,
        help='number of scenes, 1-10 (v1.0-mini names; '
        'from 2 on at least one is val)')
    parser.add_argument(
        '--val-scenes',
        type=int,
        default=defaults.val_scenes,
        help='how many of them are val scenes, 0-2 (default: one from 2 '
        'scenes on, two from 8); --scenes 5 --val-scenes 2 is the default '
        'world plus a second val scene')
    parser.add_argument(
        '--seconds',
        type=_positive(float),
        default=defaults.seconds,
        help='length of each scene, 1-20 s')
    parser.add_argument(
        '--scale',
        type=_positive(float),
        default=defaults.scale,
        help='image size relative to 1600x900, (0, 1]')
    parser.add_argument(
        '--seed',
        type=int,
        default=defaults.seed,
        help='random seed (same seed, same dataset)')
    parser.add_argument(
        '--clean',
        action='store_true',
        help='the clean world: no shadows, identical cameras without '
        'vignetting or noise (the camera options below are ignored)')
    parser.add_argument(
        '--no-shadows', action='store_true', help='no cast shadows')
    parser.add_argument(
        '--exposure-range',
        type=float,
        nargs=2,
        metavar=('LOW', 'HIGH'),
        default=defaults.exposure_range,
        help='per-camera base exposure gain range, 0 < LOW <= HIGH <= 4')
    for name, what in (('exposure_drift',
                        'amplitude of the per-frame log-gain drift'),
                       ('white_balance',
                        'largest |log| red / blue gain per camera'),
                       ('vignetting', 'light lost at the image corners'),
                       ('read_noise', 'std of the read noise, full scale'),
                       ('shot_noise', 'std of the shot noise at full scale')):
        parser.add_argument(
            '--' + name.replace('_', '-'),
            type=float,
            default=getattr(defaults, name),
            help=f'{what} (default {getattr(defaults, name)})')
    parser.add_argument(
        '--workers', type=_positive(int), default=1, help='render processes')
    parser.add_argument(
        '--overwrite',
        action='store_true',
        help='replace an existing synthetic dataset at --out')
    return parser, parser.parse_args(argv)


def main(argv: Optional[List[str]] = None) -> None:
    """Generate the dataset the command line asks for."""
    parser, args = parse_args(argv)
    start = time.time()
    try:
        cfg = SyntheticConfig(
            scenes=args.scenes,
            val_scenes=args.val_scenes,
            seconds=args.seconds,
            scale=args.scale,
            seed=args.seed,
            clean=args.clean,
            shadows=not args.no_shadows,
            exposure_range=tuple(args.exposure_range),
            exposure_drift=args.exposure_drift,
            white_balance=args.white_balance,
            vignetting=args.vignetting,
            read_noise=args.read_noise,
            shot_noise=args.shot_noise)
        out = generate(
            args.out, cfg, workers=args.workers, overwrite=args.overwrite)
    except (ValueError, FileExistsError) as err:
        parser.error(str(err))
    print(f'\nwrote {out} in {time.time() - start:.1f} s')


if __name__ == '__main__':
    main()
