"""Learning curves of trained runs: a Markdown table and a PNG per metric.

    python tools/plot_curves.py --run BEVFormer work_dirs/a work_dirs/b \\
        --run camera-only work_dirs/c --key depth/abs_rel \\
        --key train/depth/dense/abs_rel --out work_dirs/curves.png

Each ``--run LABEL DIR [DIR ...]`` is one configuration, its DIRs the seeds
(mean line, min-max band). Reads ``<DIR>/*/vis_data/scalars.json`` (see
``projects/bevscope/visualization/curves.py``); a metric ``a/b`` goes to
``<out stem>_a_b.png``.
"""
import argparse
import os.path as osp
import sys

sys.path.insert(0, osp.dirname(osp.dirname(osp.abspath(__file__))))

from projects.bevscope.visualization import curves as lc  # noqa: E402


def parse_args() -> argparse.Namespace:
    """Command-line arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument(
        '--run',
        nargs='+',
        action='append',
        required=True,
        metavar=('LABEL', 'DIR'),
        help='a label and the work dirs of its seeds')
    parser.add_argument(
        '--key', action='append', required=True, help='metric to draw')
    parser.add_argument('--out', required=True, help='PNG path (stem)')
    parser.add_argument(
        '--iters-per-epoch',
        type=int,
        help='place validations that logged no train_iter')
    args = parser.parse_args()
    for run in args.run:
        if len(run) < 2:
            parser.error(f'--run {run[0]}: give a label and at least one '
                         f'work dir')
    return args


def main() -> None:
    """Read every run, print the table, write the PNGs."""
    args = parse_args()
    try:
        records = {
            run[0]:
            [lc.read_val_records(d, args.iters_per_epoch) for d in run[1:]]
            for run in args.run
        }
        stem = osp.splitext(args.out)[0]
        for key in args.key:
            runs = {
                label: [lc.curve(r, key) for r in seeds]
                for label, seeds in records.items()
            }
            print(f'\n{key} (mean [min, max] over seeds)\n')
            print(lc.curve_table(runs))
            path = f'{stem}_{key.replace("/", "_")}.png'
            print(lc.plot_curves(runs, path, key))
    except (FileNotFoundError, KeyError, ValueError) as err:
        sys.exit(f'plot_curves: {err}')


if __name__ == '__main__':
    main()
