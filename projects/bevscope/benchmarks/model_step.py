"""The model benchmark: one (config, size, variant) measured in a process.

:func:`measure_model` builds the model with random weights and times its
inference (with and without the history cache) and its optimizer step
(float32, and mixed precision in rounds interleaved with it);
:func:`model_worker_command` and :func:`run_model_worker` run it in a fresh
process per measurement (docs/benchmarks.md; ``tools/benchmark.py``).
"""
import json
import subprocess
import sys
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmengine.optim import build_optim_wrapper
from mmengine.registry import init_default_scope

from ..engine import cpu_bf16_support
from ..utils import load_config
from .model_inputs import FRAME_KEYS, history_ids, rig_batch, samples
from .profiler import top_operators
from .timing import max_rss_mib, timed, timed_pair

#: The two variants of a config: as it is, and camera-only fusion.
VARIANTS = ('bev', 'camera-only')


def parse_size(text: str) -> Tuple[int, int]:
    """``'352x640'`` -> ``(352, 640)``; both divisible by 32.

    Raises:
        SystemExit: With a one-line message, for any other text.
    """
    try:
        h, w = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise SystemExit(f'error: size {text!r} is not HxW, e.g. 352x640')
    if h % 32 or w % 32:
        raise SystemExit(f'error: size {text} must be divisible by 32')
    return h, w


def load_benchmark_config(path: str, variant: str):
    """The config of one variant, with random weights (timing does not
    need, or download, ImageNet weights); ``camera-only`` drops the BEV
    encoder and the image neck."""
    cfg = load_config(path)
    model = cfg.model
    model.backbone.init_cfg = None
    model.pose_net.pretrained = None
    if variant == 'camera-only':
        model.bev_encoder = None
        model.img_neck = None
    return cfg


def default_sizes(cfg) -> List[str]:
    """The config's ``img_size`` (where it has one) and the paper's
    352x640, as ``HxW``."""
    img_size = cfg.get('img_size')
    return ([f'{img_size[0]}x{img_size[1]}'] if img_size else []) + ['352x640']


def config_name(path: str) -> str:
    """``configs/bevscope_bevdet_synthetic.py`` -> ``bevdet_synthetic``."""
    name = Path(path).stem
    return name[len('bevscope_'):] if name.startswith('bevscope_') else name


def measure_model(config: str,
                  size: str,
                  variant: str,
                  iters: int = 3,
                  device: str = 'cpu',
                  clock: str = 'wall',
                  threads: Optional[int] = None,
                  train: bool = True,
                  profile: int = 0,
                  amp: bool = False) -> Dict[str, object]:
    """Measure one (size, variant) of a config in this process.

    Args:
        config (str): The config's path.
        size (str): ``HxW`` (:func:`parse_size`).
        variant (str): One of :data:`VARIANTS`.
        iters (int): Timed repetitions after one warm-up. Defaults to 3.
        device (str): ``cpu`` or ``cuda``. Defaults to ``'cpu'``.
        clock (str): ``wall`` or ``cpu`` (process CPU time). Defaults to
            ``'wall'``.
        threads (int, optional): torch threads. Defaults to torch's.
        train (bool): Also time the optimizer step. Defaults to True.
        profile (int): Operators of the profiler table per step (0: no
            profile). Defaults to 0.
        amp (bool): Also time the step under mixed precision, interleaved
            with the float32 step. Defaults to False.

    Returns:
        dict: ``params`` (M), ``cameras``, ``clock``, ``detection``,
        ``infer`` (s), ``cached`` (s, encoders with a history cache),
        ``peak_infer`` (MiB) and, with ``train``, ``train`` (s),
        ``peak_train`` (MiB), ``train_amp`` (s) and ``amp`` (what the
        mixed precision is); ``profile``: step -> table.
    """
    if threads:
        torch.set_num_threads(threads)
    h, w = parse_size(size)
    cfg = load_benchmark_config(config, variant)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model).to(device)
    cams = list(cfg.model.cam_names)
    train_ids = history_ids(cfg.train_dataloader)
    test_ids = history_ids(cfg.val_dataloader)
    train_in = rig_batch(cams, train_ids, h, w, device)
    frames = [train_ids.index(f) for f in test_ids]
    test_in = {
        k: v[:, :, frames] if k in FRAME_KEYS else v
        for k, v in train_in.items()
    }
    optim = build_optim_wrapper(model, cfg.optim_wrapper)
    det_head = getattr(model, 'det_head', None)
    num_classes = 0 if det_head is None else sum(det_head.num_classes)

    def train_with(wrapper):
        with wrapper.optim_context(model):
            losses = model.loss(
                train_in,
                samples(
                    cams,
                    train_ids,
                    h,
                    w,
                    num_classes=num_classes,
                    device=device))
        wrapper.update_params(sum(losses.values()))

    def train_step():
        train_with(optim)

    if amp:
        amp_optim = build_optim_wrapper(
            model,
            dict(
                cfg.optim_wrapper,
                type='BEVScopeAmpOptimWrapper'
                if device == 'cuda' else 'CPUBF16OptimWrapper'))

        def train_step_amp():
            train_with(amp_optim)

    @torch.no_grad()
    def infer():
        model.predict(test_in, samples(cams, test_ids, h, w))

    step = iter(range(10**6))

    @torch.no_grad()
    def infer_in_scene_order():
        # keyframe k after k - 1: the history cache hits after the first
        model.predict(test_in, samples(cams, test_ids, h, w, next(step)))

    result = dict(
        params=sum(p.numel() for p in model.parameters()) / 1e6,
        cameras=len(cams),
        clock=clock,
        detection=det_head is not None)
    if device == 'cuda':
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        base = max_rss_mib()
    model.eval()
    result['infer'] = timed(infer, iters, device, clock)
    encoder = model.bev_encoder
    if (encoder is not None and encoder.uses_history and model.temporal_bev
            and model.history_cache and test_ids[-1] == 'prev_keyframe'):
        result['cached'] = timed(infer_in_scene_order, iters, device, clock)
    if device == 'cuda':
        result['peak_infer'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
        torch.cuda.reset_peak_memory_stats()
    else:
        result['peak_infer'] = max_rss_mib() - base
    if profile:
        result['profile'] = dict(infer=top_operators(infer, device, profile))
    if not train:
        return result
    model.train()
    if amp:
        result['train'], result['train_amp'] = timed_pair(
            train_step, train_step_amp, iters, device, clock)
        if device != 'cuda':
            result['amp'] = 'bf16: ' + cpu_bf16_support()[1]
        else:
            result['amp'] = 'float16 (BEVScopeAmpOptimWrapper)'
    else:
        result['train'] = timed(train_step, iters, device, clock)
    if device == 'cuda':
        result['peak_train'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
    else:
        result['peak_train'] = max_rss_mib() - base
    if profile:
        result['profile']['train'] = top_operators(train_step, device, profile)
        if amp:
            result['profile']['train_amp'] = top_operators(
                train_step_amp, device, profile)
    return result


def model_worker_command(script: str,
                         config: str,
                         size: str,
                         variant: str,
                         iters: int = 3,
                         device: str = 'cpu',
                         clock: str = 'wall',
                         threads: Optional[int] = None,
                         train: bool = True,
                         profile: int = 0,
                         amp: bool = False) -> List[str]:
    """The command line that runs :func:`measure_model` through
    ``script`` (``tools/benchmark.py``'s hidden ``--worker``); the
    arguments are :func:`measure_model`'s."""
    cmd = [
        sys.executable, script, '--config', config, '--iters',
        str(iters), '--device', device, '--worker', size, variant
    ]
    if threads:
        cmd += ['--threads', str(threads)]
    cmd += ['--clock', clock]
    if not train:
        cmd.append('--no-train')
    if profile:
        cmd += ['--profile', str(profile)]
    if amp:
        cmd.append('--amp')
    return cmd


def run_model_worker(cmd: List[str], cwd: str, what: str) -> Dict[str, object]:
    """Run a worker command and read its result, the last JSON line of
    its output.

    Raises:
        SystemExit: Naming ``what`` with the end of the worker's stderr,
            where it failed or printed no result.
    """
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('{')]
    if proc.returncode or not lines:
        raise SystemExit(f'error: benchmark of {what} '
                         f'failed:\n{proc.stderr[-3000:]}')
    return json.loads(lines[-1])


def plan(configs: Sequence[str],
         sizes: Sequence[str]) -> Iterator[Tuple[str, str, str, str]]:
    """The measurements of a benchmark, in order: per size (repeats left
    out), camera-only fusion of the first config, then every config.

    Yields:
        tuple[str, str, str, str]: ``(size, config, variant, name)``, the
        name the report gives the row. Each size is checked
        (:func:`parse_size`) as its turn comes.
    """
    runs = [(configs[0], 'camera-only')] + [(c, 'bev') for c in configs]
    for size in dict.fromkeys(sizes):
        parse_size(size)
        for config, variant in runs:
            name = 'camera-only' if variant == 'camera-only' else \
                config_name(config)
            yield size, config, variant, name
