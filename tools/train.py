"""Train a BEVScope model with mmengine's Runner.

    python tools/train.py CONFIG [--work-dir D] [--resume [CKPT]] [--amp]
                          [--cfg-options k=v ...] [--launcher pytorch]

Run from the repository root; the config's ``custom_imports`` loads the
plugin (``projects.bevscope``).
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
        description='Train a BEVScope self-supervised depth model')
    parser.add_argument('config', help='train config file path')
    parser.add_argument(
        '--resume',
        nargs='?',
        const='auto',
        help='resume from CKPT, or from the latest checkpoint in the work '
        'dir when no path is given')
    parser.add_argument(
        '--amp',
        action='store_true',
        help='mixed precision: float16 on CUDA, bf16 on a CPU with native '
        'bf16 (AVX512-BF16/AMX), else float32 with a notice')
    parser.add_argument(
        '--auto-scale-lr',
        action='store_true',
        help='scale the learning rate by the actual total batch size')
    bevscope_utils.add_runner_args(parser, 'tools/dist_train.sh')
    return parser.parse_args(argv)


def set_amp(cfg, cuda=None, cpu_support=None):
    """Mixed precision for the device the Runner will train on.

    CUDA: mmengine's AmpOptimWrapper (float16, dynamic loss scale), made to
    skip a step without gradients (a skipped non-finite loss). CPU: bf16
    autocast (``CPUBF16OptimWrapper``) where the CPU has native bf16;
    elsewhere one line says why and training stays float32.

    Args:
        cfg (Config): The training config, changed in place.
        cuda (bool, optional): Train on CUDA; defaults to whether it is
            available.
        cpu_support (tuple, optional): ``(native, reason)`` of
            ``cpu_bf16_support()``; detected when None.
    """
    import torch

    from projects.bevscope.engine import cpu_bf16_support
    if cuda is None:
        cuda = torch.cuda.is_available()
    wrapper = cfg.optim_wrapper.get('type', 'OptimWrapper')
    if wrapper not in ('OptimWrapper', 'AmpOptimWrapper'):
        return  # the config chose its own wrapper
    if cuda:
        cfg.optim_wrapper.type = 'BEVScopeAmpOptimWrapper'
        cfg.optim_wrapper.setdefault('loss_scale', 'dynamic')
        return
    native, reason = cpu_support or cpu_bf16_support()
    if native:
        cfg.optim_wrapper.type = 'CPUBF16OptimWrapper'
        cfg.optim_wrapper.pop('loss_scale', None)
        print(f'--amp: bf16 autocast on the CPU, {reason}', file=sys.stderr)
    else:
        print(f'--amp: {reason}; training in float32', file=sys.stderr)


def build_config(args):
    error = bevscope_utils.ConfigError
    cfg = bevscope_utils.runner_config(args)
    if args.amp:
        set_amp(cfg)
    if args.auto_scale_lr:
        if 'auto_scale_lr' not in cfg:
            raise error(f'{args.config} has no auto_scale_lr entry '
                        '(base_batch_size) for --auto-scale-lr')
        cfg.auto_scale_lr.enable = True
    if args.resume == 'auto':
        cfg.resume = True
        cfg.load_from = None
    elif args.resume is not None:
        if not osp.isfile(args.resume):
            raise error(f'checkpoint to resume from not found: {args.resume}')
        cfg.resume = True
        cfg.load_from = args.resume
    return cfg


def main(argv=None):
    args = parse_args(argv)
    try:
        cfg = build_config(args)
    except bevscope_utils.ConfigError as err:
        sys.exit(f'error: {err}')
    bevscope_utils.run_runner(cfg, ('train_dataloader', 'val_dataloader'),
                              'train')


if __name__ == '__main__':
    main()
