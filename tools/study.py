"""Run a study (configs x seeds at one budget) and tabulate mean and spread.

    python tools/study.py STUDY [--jobs N] [--threads T] [--work-dir D]
                          [--cfg-options k=v ...] [--report-only]
                          [--no-reuse] [--launcher {local,slurm,...}]
                          [--partition P --gpus G --cpus C --time MIN
                           --mem GB --slurm-extra k=v ...]

A study file is a small Python file under ``configs/studies/``, read with
mmengine's ``Config`` (so it may inherit ``_base_``). It defines

- ``title`` (str): the table's heading;
- ``runs`` (list of dict): ``name`` (the table row), ``config`` (a path;
  like the other tools, this one runs from the repository root) and
  optionally ``cfg_options`` (dict, dotted
  keys as ``--cfg-options``) for this run only;
- ``seeds`` (list of int): each run trains once per seed
  (``randomness.seed``);
- ``cfg_options`` (dict): the budget and anything else every run shares,
  e.g. ``{'train_cfg.max_epochs': 3, 'param_scheduler.1.milestones': [2]}``;
- optionally ``subsets`` (metric groups to tabulate: ``''`` for all
  samples, ``'dynamic'``, ``'moving_objects'``, ...; default: every group
  the metric reported), ``metrics`` (default Abs Rel, Sq Rel, RMSE, a1) and
  ``claims`` (list of dict: ``claim``, ``better``, ``worse`` (run names),
  ``subset``, ``metric``, optional ``protocol``), each judged *held*, *not
  held* or *within the spread* from the seeds' min-max ranges, and
  *held (paired)*, *not held (paired)* or *mixed (paired)* from the
  per-seed differences;
- optionally ``eval_every`` (int): each run evaluates the test split every
  that many training steps, for learning curves.

Every run trains with the Runner set-up of ``tools/train.py``
(:func:`projects.bevscope.utils.runner_config`; validation during training
is switched off unless ``eval_every`` asks for it; the initial weights are
drawn per module name, :class:`~projects.bevscope.engine.hooks.
PairedInitHook`, so that one seed starts every variant's shared modules
alike) and is then evaluated on the test split as by ``tools/test.py``, in
a process of its own (``--threads`` OpenMP threads), ``--jobs`` of them at
a time, or (``--launcher slurm``) each as a Slurm job submitted through
submitit. Each finished run writes
``WORK_DIR/results/<run>_seed<N>.json`` (settings, times, every metric); a
run with its JSON is not run again, an interrupted one resumes from its last
checkpoint, and a run that another study in the same parent folder already
finished with identical settings (config, overrides, seed) is copied from
there rather than trained twice (``--no-reuse`` turns that off). The table,
``WORK_DIR/<study>.md``, gives per run and seed set the mean, the sample
standard deviation (n - 1) and the min-max range, per metric group (all
samples, dynamic subset, moving objects, dense GT where the metric reports
it, NuScenesMetric's mAP and NDS where the run evaluates detection) and
protocol (median scaling, scale-aware); with ``eval_every``,
``WORK_DIR/<study>_curves.md`` and ``_curves.png`` beside it give Abs Rel
at every validation; ``--report-only`` rebuilds them from the JSONs without
training and prints the table.

The work is done by :mod:`projects.bevscope.studies` (the study file, the
runs and their launchers, the statistics, the report); this script parses
the arguments and calls it.
"""

import argparse
import os.path as osp
import sys

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:  # so that custom_imports finds projects.bevscope
    sys.path.insert(0, ROOT)

# isort: off
import projects.bevscope  # noqa: E402,F401 (first: its warning filters)
from mmengine.config import DictAction  # noqa: E402

from projects.bevscope.studies import (  # noqa: E402
    LAUNCHERS, SLURM_DEFAULTS, StudyError, load_result, load_study, run_study,
    write_report)
# isort: on


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description='Train and evaluate a study (configs x seeds) and '
        'tabulate mean and spread')
    parser.add_argument('study', help='study file')
    parser.add_argument(
        '--jobs', type=int, default=1, help='runs at a time (default 1)')
    parser.add_argument(
        '--threads',
        type=int,
        default=1,
        help='OpenMP threads per run (default 1, the fastest on a shared '
        'CPU)')
    parser.add_argument(
        '--work-dir',
        help='where runs, results and the table go; defaults to '
        'work_dirs/studies/<study name>')
    parser.add_argument(
        '--cfg-options',
        nargs='+',
        action=DictAction,
        help='overrides for every run, after the study\'s own (e.g. a '
        'data_root); part of each run\'s settings')
    parser.add_argument(
        '--seeds',
        nargs='+',
        type=int,
        help='train only these of the study\'s seeds (e.g. one seed on '
        'each machine); the table shows every finished run')
    parser.add_argument(
        '--runs',
        nargs='+',
        metavar='NAME',
        help='train only the runs of these names')
    parser.add_argument(
        '--report-only',
        action='store_true',
        help='rebuild the table from the finished runs\' JSONs and print '
        'it; train nothing')
    parser.add_argument(
        '--no-reuse',
        action='store_true',
        help='train every run even if another study beside this one (in '
        'the parent of its work dir) finished the identical run')
    parser.add_argument(
        '--launcher',
        choices=LAUNCHERS,
        default='local',
        help='local: each run a process of this machine (default); slurm: '
        'each run a Slurm job through submitit, with the resources below; '
        'submitit-local: the slurm path with submitit\'s local executor '
        '(each job a process of this machine)')
    slurm = parser.add_argument_group(
        'Slurm jobs (--launcher slurm / submitit-local), one per run')
    defaults = SLURM_DEFAULTS
    slurm.add_argument(
        '--partition', help='Slurm partition (default: the cluster\'s)')
    slurm.add_argument(
        '--gpus',
        type=int,
        default=defaults['gpus'],
        choices=(0, 1),
        help=f'GPUs per run (a run is one process; default '
        f'{defaults["gpus"]})')
    slurm.add_argument(
        '--cpus',
        type=int,
        default=defaults['cpus'],
        help=f'CPUs per run (default {defaults["cpus"]})')
    slurm.add_argument(
        '--time',
        type=int,
        default=defaults['time'],
        help=f'time limit per run in minutes (default {defaults["time"]}); '
        'a run stopped by it resumes when the study is started again')
    slurm.add_argument(
        '--mem',
        type=float,
        default=defaults['mem'],
        help=f'memory per run in GB (default {defaults["mem"]})')
    slurm.add_argument(
        '--slurm-extra',
        nargs='+',
        action=DictAction,
        metavar='KEY=VALUE',
        help='further #SBATCH options, e.g. account=lab qos=normal')
    args = parser.parse_args(argv)
    if args.jobs < 1 or args.threads < 1:
        parser.error('--jobs and --threads must be >= 1')
    if args.cpus < 1 or args.time < 1 or args.mem <= 0:
        parser.error('--cpus, --time and --mem must be positive')
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    try:
        study = load_study(args.study, args.work_dir, args.cfg_options)
        reuse_root = None if args.no_reuse else osp.dirname(study['work_dir'])
        slurm = dict(
            partition=args.partition,
            gpus=args.gpus,
            cpus=args.cpus,
            time=args.time,
            mem=args.mem,
            extra=args.slurm_extra)
        failed = [] if args.report_only else run_study(
            study,
            args.jobs,
            args.threads,
            reuse_root,
            args.launcher,
            slurm,
            seeds=args.seeds,
            runs=args.runs)
        if failed:  # the table still shows the runs that finished
            finished = any(load_result(spec) for spec in study['specs'])
            if finished:
                print(f'[study] table: {write_report(study)}', flush=True)
            sys.exit(f'error: {len(failed)} run(s) failed: '
                     f'{", ".join(failed)} (logs: study.log in each work '
                     'dir)')
        path = write_report(study)
        if args.report_only:  # the table itself, then where it is
            with open(path, encoding='utf-8') as f:
                print(f.read(), flush=True)
        print(f'[study] table: {path}', flush=True)
    except StudyError as err:
        sys.exit(f'error: {err}')


if __name__ == '__main__':
    main()
