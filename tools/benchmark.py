"""Cost of BEVScope's BEV encoders and of camera-only fusion, side by side.

    python tools/benchmark.py [--config CFG [--config CFG ...]]
                              [--sizes 96x160 352x640] [--iters 3]
                              [--device cpu|cuda] [--no-train] [--profile [N]]
                              [--amp] [--out F.json]

For each input size, each config (default: the four synthetic encoder
configs, BEVFormer, BEVFormer-tiny, BEVDet, BEVDet4D, and the joint depth +
detection BEVFormer config) and ``camera-only``
(the first config with ``bev_encoder=None, img_neck=None``; every encoder
config equals it but for the encoder) one fresh subprocess builds the model
with random weights and a batch of one sample (every camera of the config,
the nuScenes rig of ``projects.bevscope.synthetic``, random smooth images),
then reports

* ``params``: parameter count (M);
* ``infer``: median latency (s) of ``predict`` for one sample of N cameras,
  with the frames the config evaluates on, the history frame's BEV computed
  (a scene start, or ``history_cache=False``);
* ``cached``: the same with the history cache hit (scene-ordered
  evaluation: the previous keyframe's state reused), for encoders with a
  history; ``infer / cached`` is what the cache saves;
* ``train``: median time (s) of one optimizer step (loss, backward and the
  config's ``optim_wrapper``, Adam) on
  the training frames and the history frame;
* ``peak``: peak memory (MiB) of inference and of training. On CPU the
  growth of the process's peak resident set (``ru_maxrss``) over what it
  held after building model and batch; on CUDA ``max_memory_allocated``.

* ``train_amp`` (``--amp``): the same step under mixed precision (bf16
  autocast with ``CPUBF16OptimWrapper`` on the CPU, the float16
  ``BEVScopeAmpOptimWrapper`` of ``train.py --amp`` on CUDA), timed in
  rounds interleaved with the float32 step in the same process (each
  round runs both, the order alternating), so that a machine's drift
  hits both alike; the report gives float32 / amp per run. On a CPU
  without native bf16 the step is emulated (``cpu_bf16_support``); it is
  measured anyway, and said so.

``--profile N`` adds, per run, the torch profiler's table of the N operators
with the most self time in one inference and one training step.

The default sizes are the first config's ``img_size`` and the paper's
352x640. The last lines give each encoder's cost over camera-only fusion
and each joint (``_det``) config's over its depth-only config; a joint
model trains on random boxes, ``BOXES_PER_CLASS`` of each class
(``projects/bevscope/benchmarks/model_inputs.py``).
"""
import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from projects.bevscope import benchmarks  # noqa: E402

DEFAULT_CONFIGS = [
    f'configs/bevscope_{name}_synthetic.py'
    for name in ('bevformer', 'bevformer_det', 'bevformer-tiny', 'bevdet',
                 'bevdet4d')
]


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument(
        '--config',
        action='append',
        dest='configs',
        help='a config to measure (repeat for several; default: '
        f'{", ".join(DEFAULT_CONFIGS)})')
    parser.add_argument(
        '--sizes',
        nargs='+',
        default=None,
        help="HxW input sizes (default: the config's img_size and 352x640)")
    parser.add_argument(
        '--iters',
        type=int,
        default=3,
        help='timed repetitions after one warm-up')
    parser.add_argument(
        '--device',
        default=None,
        help='cpu or cuda (default: cuda if available)')
    parser.add_argument(
        '--threads',
        type=int,
        default=None,
        help="torch threads on CPU (default: torch's)")
    parser.add_argument(
        '--clock',
        choices=tuple(benchmarks.CLOCKS),
        default='wall',
        help='wall time, or the process CPU time (on a CPU shared with '
        'other jobs, with --threads 1: the compute, not the waiting)')
    parser.add_argument(
        '--no-train',
        action='store_true',
        help='measure inference only (e.g. a large config on a small host)')
    parser.add_argument(
        '--profile',
        type=int,
        nargs='?',
        const=5,
        default=0,
        metavar='N',
        help='also profile one inference and one training step and print '
        'the N operators with the most self time (default 5)')
    parser.add_argument(
        '--amp',
        action='store_true',
        help='also time the training step under mixed precision (bf16 '
        'autocast on the CPU), interleaved with the float32 step')
    parser.add_argument('--out', help='also write the results as JSON')
    parser.add_argument(
        '--worker',
        nargs=2,
        metavar=('SIZE', 'VARIANT'),
        help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.device is None:
        args.device = 'cuda' if torch.cuda.is_available() else 'cpu'
    options = dict(
        iters=args.iters,
        device=args.device,
        clock=args.clock,
        threads=args.threads,
        train=not args.no_train,
        profile=args.profile,
        amp=args.amp)
    if args.worker:
        print(
            json.dumps(
                benchmarks.measure_model(args.configs[0], *args.worker,
                                         **options)))
        return
    configs = args.configs or DEFAULT_CONFIGS
    for config in configs:
        if not (ROOT / config).is_file() and not Path(config).is_file():
            raise SystemExit(f'error: config not found: {config}')
    sizes = args.sizes or benchmarks.default_sizes(
        benchmarks.load_benchmark_config(configs[0], 'bev'))
    results = []
    for size, config, variant, name in benchmarks.plan(configs, sizes):
        cmd = benchmarks.model_worker_command(__file__, config, size, variant,
                                              **options)
        res = benchmarks.run_model_worker(cmd, ROOT,
                                          f'{config} {size} {variant}')
        res.update(size=size, variant=variant, config=config, name=name)
        results.append(res)
        print(f'{size} {name}: {res}', file=sys.stderr, flush=True)
    print(benchmarks.report(results, args.device))
    for section in benchmarks.profile_sections(results):
        print(section)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2))


if __name__ == '__main__':
    main()
