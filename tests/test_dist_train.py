"""``tools/dist_train.sh CONFIG 2`` on the CPU (gloo) trains like one process
with the same total batch.

Two processes with one sample each see, at every step, the same two samples
as one process with a batch of two (unshuffled sampler: rank r reads samples
r, r + 2, ...); DDP averages their gradients and the logged losses are
averaged over the ranks, so the loss curves agree up to BatchNorm statistics
(6 images per process instead of 12) and the per-sample weighting of the
photometric mean: measured within 6 % here, where rank 0's own loss (what
mmengine logs without the averaging) is 26 % off at the first step.
"""
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ITERS = 3

CONFIG = """
_base_ = [{base!r}]
data_root = {data_root!r}
train_dataloader = dict(
    batch_size={batch},
    num_workers=0,
    persistent_workers=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(data_root=data_root, ann_file={ann_file!r}))
train_cfg = dict(
    _delete_=True, type='IterBasedTrainLoop', max_iters={iters},
    val_interval=1000)
val_dataloader = None
val_cfg = None
val_evaluator = None
param_scheduler = []
default_hooks = dict(
    logger=dict(interval=1), checkpoint=dict(by_epoch=False, interval=1000))
log_processor = dict(by_epoch=False, window_size=1)
"""


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def losses(work_dir):
    scalars = list(Path(work_dir).glob('*/vis_data/scalars.json'))
    assert len(scalars) == 1, scalars
    rows = [json.loads(line) for line in scalars[0].read_text().splitlines()]
    return [row['loss'] for row in rows if 'loss' in row]


def train(tmp_path, synthetic_infos, batch, gpus):
    config = tmp_path / f'dist_b{batch}_n{gpus}.py'
    config.write_text(
        CONFIG.format(
            base=str(ROOT / 'configs/bevscope_bevformer_synthetic.py'),
            data_root=synthetic_infos['data_root'] + '/',
            ann_file=synthetic_infos['train'],
            batch=batch,
            iters=ITERS))
    work_dir = tmp_path / config.stem
    env = dict(
        os.environ,
        PORT=str(free_port()),
        PYTHON=sys.executable,
        OMP_NUM_THREADS='1')
    if gpus > 1:
        cmd = ['bash', 'tools/dist_train.sh', str(config), str(gpus)]
    else:
        cmd = [sys.executable, 'tools/train.py', str(config)]
    result = subprocess.run(
        cmd + ['--work-dir', str(work_dir)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    return losses(work_dir)


def test_two_cpu_processes_match_one_with_the_same_total_batch(
        tmp_path, synthetic_infos):
    single = train(tmp_path, synthetic_infos, batch=2, gpus=1)
    dist = train(tmp_path, synthetic_infos, batch=1, gpus=2)
    assert len(single) == len(dist) == ITERS
    for step, (a, b) in enumerate(zip(single, dist)):
        assert abs(a - b) <= 0.1 * abs(a), (step, single, dist)
