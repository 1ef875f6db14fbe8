"""Write a synthetic surround-view dataset in the nuScenes v1.0 format.

    python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
    python tools/create_synthetic_nuscenes.py --out /tmp/tiny --scenes 2 \\
        --seconds 3 --scale 0.1 --workers 2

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
        '--workers', type=_positive(int), default=1, help='render processes')
    parser.add_argument(
        '--overwrite',
        action='store_true',
        help='replace an existing synthetic dataset at --out')
    return parser, parser.parse_args(argv)


def main(argv: Optional[List[str]] = None) -> None:
    """Generate the dataset the command line asks for."""
    parser, args = parse_args(argv)
    cfg = SyntheticConfig(
        scenes=args.scenes,
        seconds=args.seconds,
        scale=args.scale,
        seed=args.seed)
    start = time.time()
    try:
        out = generate(
            args.out, cfg, workers=args.workers, overwrite=args.overwrite)
    except (ValueError, FileExistsError) as err:
        parser.error(str(err))
    print(f'\nwrote {out} in {time.time() - start:.1f} s')


if __name__ == '__main__':
    main()
