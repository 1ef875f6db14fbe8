"""The tiny study the study tests share: the synthetic BEVFormer config at
a tiny size on the test world and a camera-only variant, a study of both
with two seeds and learning curves, a hook that kills a run on request,
and a reader of the study's Markdown tables.

The ``tiny_study`` fixture (``tests/conftest.py``) trains the study once per
session (:func:`train_tiny_study`); the tests of the study package, of its
resume and of ``tools/study.py`` read and extend that one run.
"""
import contextlib
import io
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The synthetic config at a tiny size on the fixture's world; the second
# config is camera-only (no BEV encoder).
TINY = """
_base_ = [{base!r}]
data_root = {data_root!r}
resize = dict(type='SurroundResizeCrop', size=(64, 96))
train_pipeline = [
    resize if t['type'] == resize['type'] else t
    for t in _base_.train_pipeline if t['type'] != 'SurroundColorJitter'
]
test_pipeline = [
    resize if t['type'] == resize['type'] else t
    for t in _base_.test_pipeline
]
loader = dict(num_workers=0, persistent_workers=False)
train_dataloader = dict(
    **loader,
    dataset=dict(
        data_root=data_root, ann_file={train!r}, pipeline=train_pipeline))
test_dataloader = dict(
    **loader,
    dataset=dict(
        data_root=data_root, ann_file={val!r}, pipeline=test_pipeline))
model = dict(
    backbone=dict(base_channels=8),
    img_neck=dict(out_channels=16),
    bev_encoder=dict(
        embed_dims=16, bev_h=8, bev_w=8, num_layers=1, num_heads=2,
        num_points_in_pillar=2, num_points_spatial=2, num_points_temporal=2,
        feedforward_channels=32, dropout=0.0),
    depth_head=dict(
        patch_size=4, grid=(2, 3), num_layers=1, head_dims=8,
        dec_channels=(4, 8, 8, 16, 16)),
    pose_net=dict(
        encoder=dict(base_channels=8), encoder_channels=64,
        dec_channels=16))
"""
CAMERA_ONLY = """
_base_ = ['./tiny_bev.py']
model = dict(bev_encoder=None, img_neck=None)
test_dataloader = dict(dataset=dict(frame_ids=[0]))
"""


def write_configs(folder: Path, synthetic_infos: dict, extra: str = ''):
    """Write ``tiny_bev.py`` (with ``extra`` appended) and ``tiny_cam.py``
    (inheriting it) into ``folder``; return their paths.

    Args:
        folder (Path): Where the configs go.
        synthetic_infos (dict): The ``synthetic_infos`` fixture.
        extra (str): Config text appended to ``tiny_bev.py``. Defaults to
            ''.

    Returns:
        tuple[Path, Path]: The BEVFormer and camera-only configs.
    """
    bev, cam = folder / 'tiny_bev.py', folder / 'tiny_cam.py'
    bev.write_text(
        TINY.format(
            base=str(ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'),
            data_root=synthetic_infos['data_root'] + '/',
            train=synthetic_infos['train'],
            val=synthetic_infos['val']) + extra)
    cam.write_text(CAMERA_ONLY)
    return bev, cam


#: A hook that SIGKILLs its run's process (as the end of a job or of the
#: machine would, nothing cleaned up) right after the first epoch's
#: checkpoint, when the environment has KILL_AFTER_FIRST_CHECKPOINT;
#: otherwise it does nothing. Imported by the runs from ``kill_hook.py``.
KILL_HOOK = '''
import os
import signal

from mmengine.hooks import Hook
from mmengine.registry import HOOKS


@HOOKS.register_module()
class KillAfterFirstCheckpoint(Hook):
    """SIGKILL this process after the first epoch's checkpoint, when
    KILL_AFTER_FIRST_CHECKPOINT is set."""
    priority = 'LOWEST'  # after CheckpointHook

    def after_train_epoch(self, runner):
        if os.environ.get('KILL_AFTER_FIRST_CHECKPOINT') and runner.epoch == 0:
            os.kill(os.getpid(), signal.SIGKILL)
'''
KILL_EXTRA = """
custom_imports = dict(
    imports=['projects.bevscope', 'kill_hook'], allow_failed_imports=False)
custom_hooks = _base_.custom_hooks + [dict(type='KillAfterFirstCheckpoint')]
"""
#: The tiny study: 2 configs x 2 seeds, 2 epochs of one step (both training
#: samples in a batch), the test split evaluated after every step.
STUDY = """
title = 'Tiny study'
seeds = [0, 1]
eval_every = 1
cfg_options = {{'train_cfg.max_epochs': 2, 'train_dataloader.batch_size': 2}}
runs = [
    dict(name='bev', config={bev!r}),
    dict(name='camera-only', config={cam!r},
         cfg_options={{'model.photometric_loss.alpha': 0.8}}),
]
claims = [
    dict(claim='BEV helps', better='bev', worse='camera-only', subset='',
         metric='abs_rel', protocol='scale_aware'),
]
"""
#: Run names, seeds, epochs and training steps of :data:`STUDY`.
RUNS = ('bev', 'camera-only')
SEEDS = (0, 1)
EPOCHS = STEPS = 2


def write_study(folder: Path, synthetic_infos: dict) -> Path:
    """Write the tiny study (``tiny.py``), its configs (with
    :data:`KILL_HOOK`) and ``kill_hook.py`` into ``folder``.

    Args:
        folder (Path): Where the files go; the runs import ``kill_hook``
            from it (:func:`pythonpath`).
        synthetic_infos (dict): The ``synthetic_infos`` fixture.

    Returns:
        Path: The study file.
    """
    (folder / 'kill_hook.py').write_text(KILL_HOOK)
    bev, cam = write_configs(folder, synthetic_infos, KILL_EXTRA)
    study = folder / 'tiny.py'
    study.write_text(STUDY.format(bev=str(bev), cam=str(cam)))
    return study


def pythonpath(folder: Path) -> str:
    """``PYTHONPATH`` for the runs of a study written by
    :func:`write_study` (its folder first, for ``kill_hook``)."""
    return os.pathsep.join([str(folder)] +
                           [p for p in [os.environ.get('PYTHONPATH')] if p])


def run_study(study: dict,
              folder: Path,
              may_fail: bool = False,
              **kwargs) -> str:
    """:func:`projects.bevscope.studies.run_study` of a study written by
    :func:`write_study`, it and its runs able to import ``kill_hook``.

    Args:
        study (dict): ``load_study(...)`` of it.
        folder (Path): The folder of :func:`write_study`.
        may_fail (bool): Whether a failed run is expected. Defaults to
            False (it fails the test, with the end of its log).
        **kwargs: More arguments of ``run_study`` (``jobs``, ``launcher``).

    Returns:
        str: What it printed.
    """
    from projects.bevscope.studies import run_study as run
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('PYTHONPATH', pythonpath(folder))
        patch.syspath_prepend(str(folder))  # the study checks the configs
        with contextlib.redirect_stdout(out):
            failed = run(study, **kwargs)
    if failed and not may_fail:
        logs = [
            log.read_text()[-2000:]
            for log in Path(study['work_dir']).rglob('study.log')
        ]
        pytest.fail(f'{failed} failed:\n{out.getvalue()}\n' + '\n'.join(logs))
    return out.getvalue()


def train_tiny_study(folder: Path, synthetic_infos: dict):
    """Write the tiny study into ``folder`` and train it (2 runs at a time)
    into ``folder / 'out'``, its table written.

    Returns:
        tuple[Path, Path, str]: The study file, the work dir and what the
        study printed.
    """
    from projects.bevscope.studies import load_study, write_report
    study_file = write_study(folder, synthetic_infos)
    work_dir = folder / 'out'
    study = load_study(str(study_file), str(work_dir))
    printed = run_study(study, folder, jobs=2)
    write_report(study)
    return study_file, work_dir, printed


def tables(markdown: str) -> dict:
    """Heading -> {first cell: {column: cell}} of a study's Markdown."""
    out, heading = {}, None
    header = None
    for line in markdown.splitlines():
        if line.startswith(('## ', '### ')):
            heading, header = line.split(' ', 1)[1], None
            out[heading] = {}
        elif heading and line.startswith('|') and '---' not in line:
            cells = [c.strip() for c in line.strip('|').split('|')]
            if header is None:
                header = cells
            else:
                out[heading][cells[0]] = dict(zip(header[1:], cells[1:]))
    return out
