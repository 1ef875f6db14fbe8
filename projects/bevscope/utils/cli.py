"""What ``tools/train.py`` and ``tools/test.py`` share: the Runner options
and how they become a config."""
import argparse
import os
import os.path as osp

from mmengine.config import Config, DictAction

from .config import load_config, use_gloo_without_cuda


def add_runner_args(parser: argparse.ArgumentParser, launcher: str) -> None:
    """Add ``--work-dir``, ``--cfg-options``, ``--launcher``, ``--local-rank``.

    Args:
        parser (argparse.ArgumentParser): The tool's parser, which already
            has a ``config`` positional.
        launcher (str): The script that launches the tool distributed,
            named in the help.
    """
    parser.add_argument(
        '--work-dir',
        help='where logs and checkpoints go; defaults to '
        './work_dirs/<config name>')
    parser.add_argument(
        '--cfg-options',
        nargs='+',
        action=DictAction,
        help='override config entries, xxx=yyy; every key must exist')
    parser.add_argument(
        '--launcher',
        choices=['none', 'pytorch', 'slurm', 'mpi'],
        default='none',
        help=f'job launcher ({launcher} uses pytorch)')
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)


def runner_config(args: argparse.Namespace) -> Config:
    """Load ``args.config`` with the overrides and the Runner options.

    Args:
        args (argparse.Namespace): Parsed options of :func:`add_runner_args`
            and ``config``.

    Returns:
        Config: With ``launcher`` and ``work_dir`` set (and the gloo set-up
        of :func:`use_gloo_without_cuda` on a CPU-only host).

    Raises:
        ConfigError: As :func:`load_config`.
    """
    os.environ.setdefault('LOCAL_RANK', str(args.local_rank))
    cfg = load_config(args.config, args.cfg_options)
    cfg.launcher = args.launcher
    use_gloo_without_cuda(cfg)
    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir') is None:
        cfg.work_dir = osp.join('./work_dirs',
                                osp.splitext(osp.basename(args.config))[0])
    return cfg
