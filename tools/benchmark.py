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
model trains on random boxes, ``BOXES_PER_CLASS`` of each class.
"""
import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np
import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VARIANTS = ('bev', 'camera-only')
FRAME_KEYS = ('imgs', 'imgs_raw', 'cam2img', 'cam2ego', 'ego2global')
DEFAULT_CONFIGS = [
    f'configs/bevscope_{name}_synthetic.py'
    for name in ('bevformer', 'bevformer_det', 'bevformer-tiny', 'bevdet',
                 'bevdet4d')
]
# boxes per class in a joint (detection) model's training batch
BOXES_PER_CLASS = 3
# sweeps (12 Hz) per keyframe (2 Hz): where a history frame lies in time
SWEEPS_PER_KEYFRAME = 6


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
        choices=('wall', 'cpu'),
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


def parse_size(text: str) -> tuple:
    try:
        h, w = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise SystemExit(f'error: size {text!r} is not HxW, e.g. 352x640')
    if h % 32 or w % 32:
        raise SystemExit(f'error: size {text} must be divisible by 32')
    return h, w


def history_ids(loader_cfg) -> list:
    """Frame ids of a dataloader's samples, the history frame last."""
    ids = list(loader_cfg.dataset.frame_ids)
    history = loader_cfg.dataset.get('history_frame')
    return ids + ([history] if history else [])


def frame_time(frame_id) -> float:
    """Time of a frame in sweeps (the history frame: one keyframe back)."""
    if isinstance(frame_id, str):
        return -SWEEPS_PER_KEYFRAME if frame_id == 'prev_keyframe' else -1
    return float(frame_id)


def load_cfg(path: str, variant: str):
    from projects.bevscope.utils import load_config
    cfg = load_config(path)
    model = cfg.model
    # Random weights: timing does not need (or download) ImageNet weights.
    model.backbone.init_cfg = None
    model.pose_net.pretrained = None
    if variant == 'camera-only':
        model.bev_encoder = None
        model.img_neck = None
    return cfg


def rig_batch(cam_names: Sequence[str], frame_ids: Sequence[int], h: int,
              w: int, device: str) -> dict:
    """Preprocessed inputs of one sample with nuScenes' camera rig.

    The ego drives forward at 5 m per frame step; images are random smooth
    textures (their content does not change the cost).
    """
    from pyquaternion import Quaternion

    from projects.bevscope.synthetic.sensors import (CAMERAS, LIDAR,
                                                     NATIVE_HEIGHT,
                                                     NATIVE_WIDTH)

    def mat(calib):
        m = np.eye(4, dtype=np.float32)
        m[:3, :3] = Quaternion(calib['rotation']).rotation_matrix
        m[:3, 3] = calib['translation']
        return m

    n, t = len(cam_names), len(frame_ids)
    cam2ego = np.stack([mat(CAMERAS[c]) for c in cam_names])
    cam2img = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    for i, cam in enumerate(cam_names):
        k = np.array(CAMERAS[cam]['camera_intrinsic'], dtype=np.float32)
        k[0] *= w / NATIVE_WIDTH  # resize the native image to (h, w)
        k[1] *= w / NATIVE_WIDTH
        k[1, 2] -= (NATIVE_HEIGHT * w / NATIVE_WIDTH - h) / 2  # centre crop
        cam2img[i, :3, :3] = k
    ego2global = np.tile(np.eye(4, dtype=np.float32), (t, 1, 1))
    ego2global[:, 0, 3] = 5.0 * np.array([frame_time(f) for f in frame_ids],
                                         dtype=np.float32)
    lidar2ego = mat(LIDAR)
    lidar2img = cam2img @ np.linalg.inv(cam2ego) @ np.linalg.inv(
        ego2global[0]) @ ego2global[0] @ lidar2ego

    raw = torch.rand(1, n, t, 3, h // 16, w // 16)
    raw = F.interpolate(raw.flatten(0, 2), (h, w), mode='bilinear')
    raw = raw.view(1, n, t, 3, h, w)
    mean = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    per_frame = np.broadcast_to  # (N, T, 4, 4) from (N, 4, 4) or (T, 4, 4)
    inputs = dict(
        imgs=(raw - mean) / std,
        imgs_raw=raw,
        cam2img=per_frame(cam2img[:, None], (n, t, 4, 4)),
        cam2ego=per_frame(cam2ego[:, None], (n, t, 4, 4)),
        ego2global=per_frame(ego2global[None], (n, t, 4, 4)),
        lidar2img=lidar2img,
        lidar2ego=lidar2ego,
        lidar_ego2global=ego2global[0])
    return {
        k: (v if torch.is_tensor(v) else torch.from_numpy(
            np.ascontiguousarray(v, dtype=np.float32))[None]).to(device)
        for k, v in inputs.items()
    }


def samples(cam_names: Sequence[str],
            frame_ids: Sequence[int],
            h: int,
            w: int,
            frame_idx: int = 0,
            num_classes: int = 0,
            device: str = 'cpu') -> list:
    """One data sample, keyframe ``frame_idx`` of one scene.

    With ``num_classes`` (a detection head), ``gt_instances_3d`` holds
    ``BOXES_PER_CLASS`` car-sized LiDAR boxes with velocity per class,
    within 40 m.
    """
    from mmdet3d.structures import Det3DDataSample, LiDARInstance3DBoxes
    from mmengine.structures import InstanceData
    sample = Det3DDataSample(
        metainfo=dict(
            cam_names=list(cam_names),
            frame_ids=list(frame_ids),
            img_shape=(h, w),
            token=f'benchmark-{frame_idx}',
            scene_token='benchmark',
            frame_idx=frame_idx))
    if num_classes:
        k = BOXES_PER_CLASS * num_classes
        gen = torch.Generator().manual_seed(frame_idx)
        boxes = torch.cat([
            80 * torch.rand(k, 2, generator=gen) - 40,
            torch.zeros(k, 1),
            torch.tensor([[4.0, 2.0, 1.5]]).expand(k, 3),
            6.3 * torch.rand(k, 1, generator=gen),
            torch.zeros(k, 2)
        ], 1)
        sample.gt_instances_3d = InstanceData(
            bboxes_3d=LiDARInstance3DBoxes(boxes.to(device), box_dim=9),
            labels_3d=torch.arange(k, device=device) % num_classes)
    return [sample]


def max_rss_mib() -> float:
    """Peak resident set of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(fn, iters: int, device: str, clock: str = 'wall') -> float:
    """Median time of ``fn`` over ``iters`` runs after one warm-up.

    ``clock='cpu'`` measures the process's CPU time (all its threads)
    instead of the wall time.
    """
    now = time.process_time if clock == 'cpu' else time.perf_counter
    fn()
    times = []
    for _ in range(iters):
        if device == 'cuda':
            torch.cuda.synchronize()
        start = now()
        fn()
        if device == 'cuda':
            torch.cuda.synchronize()
        times.append(now() - start)
    return statistics.median(times)


def timed_pair(fn_a,
               fn_b,
               iters: int,
               device: str,
               clock: str = 'wall') -> tuple:
    """Median times of ``fn_a`` and ``fn_b`` in ``iters`` interleaved
    rounds after one warm-up of each; the order within a round alternates.
    """
    now = time.process_time if clock == 'cpu' else time.perf_counter
    fn_a()
    fn_b()
    times = ([], [])
    for i in range(iters):
        for which in ((0, 1) if i % 2 == 0 else (1, 0)):
            if device == 'cuda':
                torch.cuda.synchronize()
            start = now()
            (fn_a, fn_b)[which]()
            if device == 'cuda':
                torch.cuda.synchronize()
            times[which].append(now() - start)
    return statistics.median(times[0]), statistics.median(times[1])


def top_operators(fn, device: str, rows: int) -> str:
    """Profiler table of one call of ``fn`` (after the timed runs).

    The ``rows`` operators with the most self time (CUDA time on CUDA).
    """
    from torch.profiler import ProfilerActivity, profile
    activities = [ProfilerActivity.CPU]
    if device == 'cuda':
        activities.append(ProfilerActivity.CUDA)
    with profile(activities=activities) as prof:
        fn()
        if device == 'cuda':
            torch.cuda.synchronize()
    key = f'self_{"cuda" if device == "cuda" else "cpu"}_time_total'
    return prof.key_averages().table(sort_by=key, row_limit=rows)


def worker(args: argparse.Namespace) -> Dict[str, float]:
    """Measure one (size, variant) in this process."""
    from mmdet3d.registry import MODELS
    from mmengine.optim import build_optim_wrapper
    from mmengine.registry import init_default_scope
    if args.threads:
        torch.set_num_threads(args.threads)
    size, variant = args.worker
    h, w = parse_size(size)
    device = args.device
    cfg = load_cfg(args.configs[0], variant)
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

    if args.amp:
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
        clock=args.clock,
        detection=det_head is not None)
    if device == 'cuda':
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        base = max_rss_mib()
    model.eval()
    result['infer'] = timed(infer, args.iters, device, args.clock)
    encoder = model.bev_encoder
    if (encoder is not None and encoder.uses_history and model.temporal_bev
            and model.history_cache and test_ids[-1] == 'prev_keyframe'):
        result['cached'] = timed(infer_in_scene_order, args.iters, device,
                                 args.clock)
    if device == 'cuda':
        result['peak_infer'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
        torch.cuda.reset_peak_memory_stats()
    else:
        result['peak_infer'] = max_rss_mib() - base
    if args.profile:
        result['profile'] = dict(
            infer=top_operators(infer, device, args.profile))
    if args.no_train:
        return result
    model.train()
    if args.amp:
        result['train'], result['train_amp'] = timed_pair(
            train_step, train_step_amp, args.iters, device, args.clock)
        if device != 'cuda':
            from projects.bevscope.engine import cpu_bf16_support
            result['amp'] = 'bf16: ' + cpu_bf16_support()[1]
        else:
            result['amp'] = 'float16 (BEVScopeAmpOptimWrapper)'
    else:
        result['train'] = timed(train_step, args.iters, device, args.clock)
    if device == 'cuda':
        result['peak_train'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
    else:
        result['peak_train'] = max_rss_mib() - base
    if args.profile:
        result['profile']['train'] = top_operators(train_step, device,
                                                   args.profile)
        if args.amp:
            result['profile']['train_amp'] = top_operators(
                train_step_amp, device, args.profile)
    return result


def run_worker(args: argparse.Namespace, config: str, size: str,
               variant: str) -> Dict[str, float]:
    cmd = [
        sys.executable, __file__, '--config', config, '--iters',
        str(args.iters), '--device', args.device, '--worker', size, variant
    ]
    if args.threads:
        cmd += ['--threads', str(args.threads)]
    cmd += ['--clock', args.clock]
    if args.no_train:
        cmd.append('--no-train')
    if args.profile:
        cmd += ['--profile', str(args.profile)]
    if args.amp:
        cmd.append('--amp')
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('{')]
    if proc.returncode or not lines:
        raise SystemExit(f'error: benchmark of {config} {size} {variant} '
                         f'failed:\n{proc.stderr[-3000:]}')
    return json.loads(lines[-1])


def config_name(path: str) -> str:
    """``configs/bevscope_bevdet_synthetic.py`` -> ``bevdet_synthetic``."""
    name = Path(path).stem
    return name[len('bevscope_'):] if name.startswith('bevscope_') else name


def report(results: List[dict], device: str) -> str:
    """The results as a table and each encoder's cost over camera-only."""
    keys = [
        k for k in ('params', 'train', 'train_amp', 'infer', 'cached',
                    'peak_train', 'peak_infer') if any(k in r for r in results)
    ]
    titles = dict(
        params='params M',
        train='train s',
        train_amp='train amp s',
        infer='infer s',
        cached='cached s',
        peak_train='peak train MiB',
        peak_infer='peak infer MiB')

    def cell(r, k, fmt='15.3f'):
        return f'{r[k]:{fmt}}' if k in r else f'{"-":>15}'

    width = max(len(r['name']) for r in results)
    rows = [
        f'device: {device}, {results[0].get("clock", "wall")} time, one '
        f'sample = {results[0]["cameras"]} cameras',
        f'{"size":>9} {"variant":>{width}} ' + ' '.join(f'{titles[k]:>15}'
                                                        for k in keys)
    ]
    for r in results:
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                    ' '.join(cell(r, k) for k in keys))
    rows.append('over camera-only fusion (cached: with the history cache):')
    for r in results:
        cam = next(c for c in results
                   if c['size'] == r['size'] and c['variant'] == 'camera-only')
        if r is cam:
            continue
        # the cached inference against camera-only's (it has no history)
        base = {k: cam.get('infer' if k == 'cached' else k) for k in keys}
        ratios = [
            f'{k} x{r[k] / max(base[k], 1e-9):.2f}' for k in keys
            if k in r and k != 'params'
        ]
        if 'cached' in r:
            ratios.append(f'cache saves x{r["infer"] / r["cached"]:.2f}')
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                    '  '.join(ratios))
    amp = [r for r in results if 'train_amp' in r]
    if amp:
        rows.append('mixed precision over float32, the same step in '
                    f'interleaved rounds ({amp[0]["amp"]}):')
    for r in amp:
        rows.append(f'{r["size"]:>9} {r["name"]:>{width}} train '
                    f'x{r["train"] / max(r["train_amp"], 1e-9):.2f} faster')
    joint = [(r, depth_only(r, results)) for r in results
             if r.get('detection')]
    if any(d for _, d in joint):
        rows.append('joint depth + detection over the same model without '
                    'its det_head:')
    for r, d in joint:
        if d is not None:
            ratios = [
                f'{k} x{r[k] / max(d[k], 1e-9):.2f}' for k in keys
                if k in r and k in d
            ]
            rows.append(f'{r["size"]:>9} {r["name"]:>{width}} ' +
                        '  '.join(ratios) + f'  (over {d["name"]})')
    return '\n'.join(rows)


def depth_only(joint: dict, results: List[dict]):
    """The result of a joint config's depth-only config (``_det`` left out
    of its name, e.g. ``bevformer_det_synthetic`` -> ``bevformer_synthetic``)
    at the same size, or None."""
    name = joint['name'].replace('_det', '', 1)
    same = [r for r in results if r['size'] == joint['size']]
    return next((r for r in same if r['name'] == name), None)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.device is None:
        args.device = 'cuda' if torch.cuda.is_available() else 'cpu'
    if args.worker:
        print(json.dumps(worker(args)))
        return
    configs = args.configs or DEFAULT_CONFIGS
    for config in configs:
        if not (ROOT / config).is_file() and not Path(config).is_file():
            raise SystemExit(f'error: config not found: {config}')
    sizes = args.sizes
    if sizes is None:
        cfg = load_cfg(configs[0], 'bev')
        img_size = cfg.get('img_size')
        sizes = ([f'{img_size[0]}x{img_size[1]}']
                 if img_size else []) + ['352x640']
    runs = [(configs[0], 'camera-only')] + [(c, 'bev') for c in configs]
    results = []
    for size in dict.fromkeys(sizes):
        parse_size(size)
        for config, variant in runs:
            res = run_worker(args, config, size, variant)
            name = 'camera-only' if variant == 'camera-only' else \
                config_name(config)
            res.update(size=size, variant=variant, config=config, name=name)
            results.append(res)
            print(f'{size} {name}: {res}', file=sys.stderr, flush=True)
    print(report(results, args.device))
    for r in results:
        for what, table in r.pop('profile', {}).items():
            print(f'\n{r["size"]} {r["name"]} {what}, top operators by self '
                  f'time:\n{table}')
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2))


if __name__ == '__main__':
    main()
