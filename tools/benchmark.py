"""Cost of BEVScope and of its camera-only ablation, side by side.

    python tools/benchmark.py [--config CFG] [--sizes 96x160 352x640]
                              [--iters 3] [--device cpu|cuda] [--out F.json]

For each input size and each variant (``bev``: the config's model;
``camera-only``: the same model with ``bev_encoder=None, img_neck=None``)
one fresh subprocess builds the model with random weights and a batch of one
sample (every camera of the config, the nuScenes rig of
``projects.bevscope.synthetic``, random smooth images), then reports

* ``params``: parameter count (M);
* ``infer``: median latency (s) of ``predict`` for one sample of N cameras,
  with the frames the config evaluates on (frame t-1 feeds the temporal BEV);
* ``train``: median time (s) of one optimizer step (loss, backward, Adam) on
  the training frames;
* ``peak``: peak memory (MiB) of inference and of training. On CPU the
  growth of the process's peak resident set (``ru_maxrss``) over what it
  held after building model and batch; on CUDA ``max_memory_allocated``.

The default sizes are the config's ``img_size`` and the paper's 352x640.
The last lines give BEV / camera-only ratios.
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
DEFAULT_CONFIG = 'configs/bevscope_bevformer_synthetic.py'


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', default=DEFAULT_CONFIG)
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
        '--no-train',
        action='store_true',
        help='measure inference only (e.g. a large config on a small host)')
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
    ego2global[:, 0, 3] = 5.0 * np.asarray(frame_ids, dtype=np.float32)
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


def samples(cam_names: Sequence[str], frame_ids: Sequence[int], h: int,
            w: int) -> list:
    from mmdet3d.structures import Det3DDataSample
    return [
        Det3DDataSample(
            metainfo=dict(
                cam_names=list(cam_names),
                frame_ids=list(frame_ids),
                img_shape=(h, w),
                token='benchmark'))
    ]


def max_rss_mib() -> float:
    """Peak resident set of this process so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(fn, iters: int, device: str) -> float:
    """Median wall time of ``fn`` over ``iters`` runs after one warm-up."""
    fn()
    times = []
    for _ in range(iters):
        if device == 'cuda':
            torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if device == 'cuda':
            torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def worker(args: argparse.Namespace) -> Dict[str, float]:
    """Measure one (size, variant) in this process."""
    from mmdet3d.registry import MODELS
    from mmengine.registry import init_default_scope
    if args.threads:
        torch.set_num_threads(args.threads)
    size, variant = args.worker
    h, w = parse_size(size)
    device = args.device
    cfg = load_cfg(args.config, variant)
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model).to(device)
    cams = list(cfg.model.cam_names)
    train_ids = list(cfg.train_dataloader.dataset.frame_ids)
    test_ids = list(cfg.val_dataloader.dataset.frame_ids)
    train_in = rig_batch(cams, train_ids, h, w, device)
    frames = [train_ids.index(f) for f in test_ids]
    test_in = {
        k: v[:, :, frames] if k in FRAME_KEYS else v
        for k, v in train_in.items()
    }
    optim = torch.optim.Adam(model.parameters(), lr=1e-4)

    def train_step():
        losses = model.loss(train_in, samples(cams, train_ids, h, w))
        optim.zero_grad()
        sum(losses.values()).backward()
        optim.step()

    @torch.no_grad()
    def infer():
        model.predict(test_in, samples(cams, test_ids, h, w))

    result = dict(
        params=sum(p.numel() for p in model.parameters()) / 1e6,
        cameras=len(cams))
    if device == 'cuda':
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
    else:
        base = max_rss_mib()
    model.eval()
    result['infer'] = timed(infer, args.iters, device)
    if device == 'cuda':
        result['peak_infer'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
        torch.cuda.reset_peak_memory_stats()
    else:
        result['peak_infer'] = max_rss_mib() - base
    if args.no_train:
        return result
    model.train()
    result['train'] = timed(train_step, args.iters, device)
    if device == 'cuda':
        result['peak_train'] = (torch.cuda.max_memory_allocated() -
                                base) / 2**20
    else:
        result['peak_train'] = max_rss_mib() - base
    return result


def run_worker(args: argparse.Namespace, size: str,
               variant: str) -> Dict[str, float]:
    cmd = [
        sys.executable, __file__, '--config', args.config, '--iters',
        str(args.iters), '--device', args.device, '--worker', size, variant
    ]
    if args.threads:
        cmd += ['--threads', str(args.threads)]
    if args.no_train:
        cmd.append('--no-train')
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('{')]
    if proc.returncode or not lines:
        raise SystemExit(f'error: benchmark of {size} {variant} failed:\n'
                         f'{proc.stderr[-3000:]}')
    return json.loads(lines[-1])


def report(results: List[dict], device: str) -> str:
    """The results as a table and the BEV / camera-only ratios."""
    keys = [
        k for k in ('params', 'train', 'infer', 'peak_train', 'peak_infer')
        if k in results[0]
    ]
    titles = dict(
        params='params M',
        train='train s',
        infer='infer s',
        peak_train='peak train MiB',
        peak_infer='peak infer MiB')
    rows = [
        f'device: {device}, one sample = {results[0]["cameras"]} cameras',
        f'{"size":>9} {"variant":>12} ' + ' '.join(f'{titles[k]:>15}'
                                                   for k in keys)
    ]
    for r in results:
        rows.append(f'{r["size"]:>9} {r["variant"]:>12} ' +
                    ' '.join(f'{r[k]:15.3f}' for k in keys))
    rows.append('BEV / camera-only ratios:')
    for size in dict.fromkeys(r['size'] for r in results):
        bev, cam = (
            next(r for r in results if r['size'] == size and r['variant'] == v)
            for v in VARIANTS)
        rows.append(f'{size:>9} ' +
                    '  '.join(f'{k} x{bev[k] / max(cam[k], 1e-9):.2f}'
                              for k in keys))
    return '\n'.join(rows)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.device is None:
        args.device = 'cuda' if torch.cuda.is_available() else 'cpu'
    if args.worker:
        print(json.dumps(worker(args)))
        return
    if not (ROOT / args.config).is_file() and not Path(args.config).is_file():
        raise SystemExit(f'error: config not found: {args.config}')
    sizes = args.sizes
    if sizes is None:
        cfg = load_cfg(args.config, 'bev')
        img_size = cfg.get('img_size')
        sizes = ([f'{img_size[0]}x{img_size[1]}']
                 if img_size else []) + ['352x640']
    results = []
    for size in dict.fromkeys(sizes):
        parse_size(size)
        for variant in VARIANTS:
            res = run_worker(args, size, variant)
            res.update(size=size, variant=variant)
            results.append(res)
            print(f'{size} {variant}: {res}', file=sys.stderr, flush=True)
    print(report(results, args.device))
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2))


if __name__ == '__main__':
    main()
