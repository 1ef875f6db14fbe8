"""Evaluate a BEVScope checkpoint (depth metrics per camera, both protocols).

    python tools/test.py CONFIG CHECKPOINT [--work-dir D] [--cfg-options k=v]
                         [--launcher pytorch]
"""
import argparse
import os.path as osp
import sys

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:  # so that custom_imports finds projects.bevscope
    sys.path.insert(0, ROOT)

import projects.bevscope.utils as bevscope_utils  # noqa: E402


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        description='Test (evaluate) a BEVScope model')
    parser.add_argument('config', help='test config file path')
    parser.add_argument('checkpoint', help='checkpoint file')
    bevscope_utils.add_runner_args(parser, 'tools/dist_test.sh')
    return parser.parse_args(argv)


def build_config(args):
    if not osp.isfile(args.checkpoint):
        raise bevscope_utils.ConfigError(
            f'checkpoint not found: {args.checkpoint}')
    cfg = bevscope_utils.runner_config(args)
    cfg.load_from = args.checkpoint
    return cfg


def main(argv=None):
    args = parse_args(argv)
    try:
        cfg = build_config(args)
    except bevscope_utils.ConfigError as err:
        sys.exit(f'error: {err}')
    bevscope_utils.run_runner(cfg, ('test_dataloader', ), 'test')


if __name__ == '__main__':
    main()
