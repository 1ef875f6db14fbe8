"""Create BEVScope info files (and sparse depth GT) from a dataset.

    python tools/create_data.py nuscenes --root-path data/nuscenes \
        --out-dir data/nuscenes --version v1.0-trainval --workers 8

The same command converts the synthetic world, which is written in the
nuScenes format (``--root-path data/synthetic --version v1.0-mini``).

Everything is checked before anything is written, and the outputs appear
all at once at the end; bad input (a missing or truncated table, LiDAR file
or image) stops it with one line on stderr naming the file or token, and
exit status 1.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from projects.bevscope.datasets.converters import \
    create_surround_infos  # noqa: E402
from projects.bevscope.utils import DataError  # noqa: E402


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='dataset', required=True)
    nus = sub.add_parser(
        'nuscenes', help='a nuScenes-format dataset (real or synthetic)')
    nus.add_argument('--root-path', required=True, help='dataset root')
    nus.add_argument(
        '--out-dir', help='where to write the infos (default: root path)')
    nus.add_argument(
        '--version',
        default='v1.0-trainval',
        choices=['v1.0-trainval', 'v1.0-mini', 'v1.0-test'])
    nus.add_argument(
        '--workers', type=int, default=4, help='parallel processes')
    nus.add_argument(
        '--adjacent',
        default='sweep',
        choices=['sweep', 'keyframe'],
        help='previous/next frames: 12 Hz camera sweeps or keyframes')
    nus.add_argument('--info-prefix', default='bevscope')
    nus.add_argument(
        '--min-ego-motion',
        type=float,
        default=0.1,
        help='frames where the ego moved less (m) to a neighbour are static')
    nus.add_argument(
        '--filter-val',
        action='store_true',
        help='drop static / unpaired frames from val and test too')
    nus.add_argument(
        '--overwrite-depth',
        action='store_true',
        help='recompute sparse depth files that exist (default: resume)')
    return parser.parse_args()


def main() -> None:
    """Entry point."""
    args = parse_args()
    filter_roles = ('train', 'val', 'test') if args.filter_val else ('train', )
    try:
        create_surround_infos(
            root_path=args.root_path,
            out_dir=args.out_dir,
            version=args.version,
            workers=args.workers,
            adjacent=args.adjacent,
            info_prefix=args.info_prefix,
            min_ego_motion=args.min_ego_motion,
            filter_roles=filter_roles,
            overwrite_depth=args.overwrite_depth)
    except DataError as err:
        sys.exit(f'error: {err}')


if __name__ == '__main__':
    main()
