"""Running a study's runs: the Runner config of one run, one run in a
process of its own, and the launchers that start them.

Each run is a process (``python -m projects.bevscope.studies --run-one
SPEC``, :func:`run_one`) that trains with the Runner set-up of
``tools/train.py``, tests once and writes the run's JSON;
:func:`run_study` starts the unfinished ones on this machine (``local``,
``jobs`` at a time) or as jobs through submitit (``slurm``,
``submitit-local``), after copying the runs other studies finished with
identical settings (:func:`reuse_result`). An interrupted run resumes from
its work dir's last checkpoint.
"""
import argparse
import copy
import glob
import json
import os
import os.path as osp
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Dict, List, Optional, Sequence

from mmengine.config import Config
from mmengine.runner import Runner

from ..utils import ConfigError, DataError, check_info_files, runner_config
from ..visualization.curves import read_val_records
from .spec import (StudyError, check_settings, dump_json, load_result,
                   run_settings, same_run, select_specs, slug)
from .stats import PREFIX, parse_key

#: The repository root (the folder holding ``projects/``): a run's process
#: imports the plugin from there.
ROOT = osp.dirname(
    osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__)))))
#: ``--launcher`` choices (:func:`run_study`).
LAUNCHERS = ('local', 'slurm', 'submitit-local')
#: The resources of a Slurm job (one run): partition (None: the cluster's
#: default), GPUs (one run is one process, so 0 or 1), CPUs, time limit in
#: minutes, memory in GB, further ``#SBATCH`` options.
SLURM_DEFAULTS = dict(
    partition=None, gpus=1, cpus=4, time=240, mem=32, extra=None)


def run_config(spec: dict) -> Config:
    """The Runner config of one run.

    That of ``tools/train.py`` (:func:`projects.bevscope.utils.
    runner_config`) with: resuming from the work dir's last checkpoint,
    :class:`~projects.bevscope.engine.hooks.PairedInitHook` (the initial
    weights by module name), and no validation during training, or, with
    ``eval_every``, a validation of the test split (every protocol and
    subset the test evaluator reports) every ``eval_every`` steps
    (:class:`~projects.bevscope.engine.loops.StepValTrainLoop`, which
    leaves the training as it is without them).

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.

    Returns:
        mmengine.config.Config: The config.

    Raises:
        StudyError: ``eval_every`` with a training loop that is not
            mmengine's ``EpochBasedTrainLoop``.
    """
    args = argparse.Namespace(
        config=spec['config'],
        cfg_options=spec['cfg_options'],
        work_dir=spec['work_dir'],
        launcher='none',
        local_rank=0)
    cfg = runner_config(args)
    cfg.resume = True  # from the work dir's last checkpoint, if any
    cfg.load_from = None
    cfg.custom_hooks = list(cfg.get('custom_hooks')
                            or []) + [dict(type='PairedInitHook')]
    every = spec.get('eval_every')
    if every is None:
        for key in ('val_dataloader', 'val_cfg', 'val_evaluator'):
            cfg[key] = None  # the test split is evaluated once, at the end
        return cfg
    loop = dict(cfg.train_cfg)
    if loop.pop('type', 'EpochBasedTrainLoop') != 'EpochBasedTrainLoop' or (
            not loop.pop('by_epoch', True)):
        raise StudyError(f'run "{spec["run"]}": eval_every needs '
                         f'EpochBasedTrainLoop, not {cfg.train_cfg}')
    cfg.train_cfg = dict(loop, type='StepValTrainLoop', val_every=every)
    cfg.val_dataloader = copy.deepcopy(cfg.test_dataloader)
    cfg.val_evaluator = copy.deepcopy(cfg.test_evaluator)
    cfg.val_cfg = dict(type='SplitsValLoop')  # logs train_iter
    return cfg


def read_curve(spec: dict, cam_names: Sequence[str]) -> List[dict]:
    """The validations of a run's ``scalars.json`` files, in training order.

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.
        cam_names (Sequence[str]): Camera names (their keys are left out).

    Returns:
        list[dict]: ``iter`` (training steps done) and ``metrics`` (the
        tabulated keys of :func:`parse_key`) per validation; a resumed run's
        repeated validation replaces the earlier one.
    """
    return [
        dict(
            iter=int(record['train_iter']),
            metrics={
                k: float(v)
                for k, v in record.items()
                if parse_key(k, cam_names) is not None
            }) for record in read_val_records(spec['work_dir'])
    ]


def run_one(spec: dict) -> None:
    """Train one run, evaluate it on the test split, write its JSON.

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.
    """
    cfg = run_config(spec)
    runner = Runner.from_cfg(cfg)
    start = time.time()
    runner.train()
    trained = time.time()
    metrics = runner.test()
    done = time.time()
    cam_names = list(
        cfg.test_dataloader.dataset.get('cam_names',
                                        cfg.model.get('cam_names')) or [])
    extra = {}
    if spec.get('eval_every') is not None:
        extra['curve'] = read_curve(spec, cam_names)
    dump_json(
        dict(
            run_settings(spec),
            study=spec['study'],
            run=spec['run'],
            seed=spec['seed'],
            iters=runner.iter,
            epochs=runner.epoch,
            threads=int(os.environ.get('OMP_NUM_THREADS', 0)) or None,
            train_seconds=round(trained - start, 1),
            test_seconds=round(done - trained, 1),
            cam_names=cam_names,
            finished=time.strftime('%Y-%m-%d %H:%M:%S'),
            metrics={
                k: float(v)
                for k, v in metrics.items()
            },
            **extra), spec['result'])


def _fmt_time(seconds: float) -> str:
    """Seconds as ``42 s`` or ``6.5 min``."""
    if seconds < 90:
        return f'{seconds:.0f} s'
    return f'{seconds / 60:.1f} min'


def reuse_result(spec: dict, root: str) -> bool:
    """Copy the result of an identical run finished by another study.

    A run is identical when its config file and all its overrides (seed
    and budget included) are; the copy keeps the source's metrics and
    settings, takes this study's run name, and records ``reused_from``.
    Studies are looked for in ``root/*/results/*.json``, so studies with
    the default work dirs (``work_dirs/studies/<name>``) share their runs.

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.
        root (str): The folder holding the other studies' work dirs.

    Returns:
        bool: True when a result was found and copied.
    """
    own = osp.realpath(osp.dirname(spec['result']))
    for path in sorted(glob.glob(osp.join(root, '*', 'results', '*.json'))):
        if osp.realpath(osp.dirname(path)) == own:
            continue
        try:
            with open(path) as f:
                other = json.load(f)
        except (OSError, ValueError):
            continue  # another study's problem, reported by that study
        if 'reused_from' in other or not same_run(other, spec):
            continue
        dump_json(
            dict(
                other,
                study=spec['study'],
                run=spec['run'],
                config=spec['config'],
                reused_from=osp.relpath(path, osp.dirname(spec['result']))),
            spec['result'])
        return True
    return False


def run_command(spec: dict, log: Optional[str] = None) -> List[str]:
    """The command line that trains and evaluates one run.

    ``python -m projects.bevscope.studies --run-one SPEC`` (:func:`run_one`
    in a process of its own), to start in the study's folder (relative
    config paths) with :func:`run_env`'s variables.

    Args:
        spec (dict): One entry of ``load_study(...)['specs']``.
        log (str, optional): A file that the run's output is appended to.
            Defaults to None (the output goes where the process's does).

    Returns:
        list[str]: The command's words.
    """
    command = [
        sys.executable, '-m', __package__, '--run-one',
        json.dumps(spec)
    ]
    return command + (['--log', log] if log else [])


def run_env(threads: int) -> Dict[str, str]:
    """The environment variables a run's process gets on top of this
    process's: ``threads`` OpenMP and MKL threads, and the repository root
    first on ``PYTHONPATH`` (so that ``-m`` finds the plugin from any
    folder)."""
    path = [ROOT] + [p for p in [os.environ.get('PYTHONPATH')] if p]
    return dict(
        OMP_NUM_THREADS=str(threads),
        MKL_NUM_THREADS=str(threads),
        PYTHONPATH=os.pathsep.join(path))


class _Progress:
    """The lines the study prints as runs start and end (thread-safe)."""

    def __init__(self, total: int, todo: int, jobs: Optional[int]) -> None:
        self.total, self.todo, self.jobs = total, todo, jobs
        self.lock = threading.Lock()
        self.counter = iter(range(total - todo + 1, total + 1))
        self.durations: List[float] = []
        self.failed: List[str] = []

    def start(self, spec: dict, where: str) -> int:
        """Print that ``spec`` starts; return its number."""
        with self.lock:
            index = next(self.counter)
            print(
                f'[study] run {index} of {self.total}: {spec["run"]} seed '
                f'{spec["seed"]} ({where})',
                flush=True)
        return index

    def end(self, spec: dict, index: int, elapsed: float, error: str,
            log: str) -> None:
        """Print how the run ended (``error``: '' when it exited cleanly);
        a run without its JSON has failed whatever its exit."""
        label = f'{spec["run"]} seed {spec["seed"]}'
        with self.lock:
            result = None if error else load_result(spec)
            if result is None:
                self.failed.append(label)
                print(
                    f'[study] run {index} of {self.total} FAILED ({label}, '
                    f'{error or "no result written"}); see {log}',
                    flush=True)
                return
            self.durations.append(elapsed)
            left = self.todo - len(self.durations) - len(self.failed)
            abs_rel = result['metrics'].get(f'{PREFIX}abs_rel')
            score = '' if abs_rel is None else f': Abs Rel {abs_rel:.3f}'
            eta = '' if self.jobs is None else (
                ', ETA ' +
                _fmt_time(statistics.mean(self.durations) * left / self.jobs))
            print(
                f'[study] run {index} of {self.total} done in '
                f'{_fmt_time(elapsed)} ({label}{score}); {left} left{eta}',
                flush=True)


def _run_local(todo: List[dict], progress: _Progress, jobs: int,
               threads: int) -> None:
    """Each run a process of this machine, ``jobs`` at a time."""
    env = dict(os.environ, **run_env(threads))

    def launch(spec: dict) -> None:
        log = osp.join(spec['work_dir'], 'study.log')
        index = progress.start(spec, f'log {log}')
        start = time.time()
        with open(log, 'a') as f:
            rc = subprocess.run(
                run_command(spec), env=env, stdout=f,
                stderr=subprocess.STDOUT).returncode
        progress.end(spec, index,
                     time.time() - start, f'exit {rc}' if rc else '', log)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(launch, todo))


def _run_submitit(todo: List[dict], progress: _Progress, threads: int,
                  slurm: Dict[str, Any], cluster: str) -> None:
    """Each run a job of its own through submitit, all submitted at once.

    The job runs :func:`run_command` (output to the run's ``study.log``;
    submitit's own files, the job's stderr included, in ``<run work
    dir>/submitit/``) in the repository root with ``threads`` OpenMP
    threads, and inherits the node's environment (its
    ``CUDA_VISIBLE_DEVICES``).
    """
    try:
        import submitit
    except ImportError as err:
        raise StudyError(f'--launcher slurm needs submitit (pinned in '
                         f'requirements/constraints.txt): {err}') from err
    submitted = []
    for spec in todo:
        executor = submitit.AutoExecutor(
            folder=osp.join(spec['work_dir'], 'submitit'), cluster=cluster)
        executor.update_parameters(
            name=f'{spec["study"]}:{slug(spec["run"])}:seed{spec["seed"]}',
            timeout_min=slurm['time'],
            cpus_per_task=slurm['cpus'],
            gpus_per_node=slurm['gpus'],
            mem_gb=slurm['mem'],
            slurm_partition=slurm['partition'],
            slurm_additional_parameters=dict(slurm['extra'] or {}))
        log = osp.join(spec['work_dir'], 'study.log')
        command = ['env'] + [
            f'{name}={value}' for name, value in run_env(threads).items()
        ] + run_command(spec, log)
        job = executor.submit(
            submitit.helpers.CommandFunction(command, cwd=ROOT, verbose=False))
        index = progress.start(
            spec, f'{cluster} job {job.job_id}, log {log}, job files '
            f'{job.paths.folder}')
        submitted.append((job, spec, index, log, time.time()))
    jobs = {id(job): rest for job, *rest in submitted}
    for job in submitit.helpers.as_completed([j for j, *_ in submitted],
                                             poll_frequency=5):
        spec, index, log, start = jobs[id(job)]
        try:
            job.result()
            error = ''
        except Exception as err:  # the job failed, was killed or timed out
            error = f'job {job.job_id} {job.state}: {type(err).__name__}'
        progress.end(spec, index,
                     time.time() - start, error,
                     f'{log} and {job.paths.stderr}')


def run_study(study: dict,
              jobs: int = 1,
              threads: int = 1,
              reuse_root: Optional[str] = None,
              launcher: str = 'local',
              slurm: Optional[Dict[str, Any]] = None,
              seeds: Optional[Sequence[int]] = None,
              runs: Optional[Sequence[str]] = None) -> List[str]:
    """Train and evaluate every run of the study that has not finished
    (of the chosen seeds and runs).

    Args:
        study (dict): The output of :func:`load_study`.
        jobs (int): Runs at a time (``launcher='local'``). Defaults to 1.
        threads (int): OpenMP threads per run. Defaults to 1.
        reuse_root (str, optional): Copy the results of identical runs that
            other studies under this folder finished (:func:`reuse_result`)
            instead of training them again. Defaults to None (no reuse).
        launcher (str): ``'local'`` (processes of this machine),
            ``'slurm'`` (a Slurm job per run through submitit) or
            ``'submitit-local'`` (submitit's local executor: the Slurm
            path, each job a process of this machine). Defaults to
            'local'.
        slurm (dict, optional): The jobs' resources for the submitit
            launchers: ``partition``, ``gpus``, ``cpus``, ``time``
            (minutes), ``mem`` (GB), ``extra`` (further ``#SBATCH``
            options, name -> value); see :data:`SLURM_DEFAULTS`. Defaults
            to None (those defaults).
        seeds (Sequence[int], optional): Train only these seeds of the
            study (:func:`select_specs`). Defaults to None (every seed).
        runs (Sequence[str], optional): Train only the runs of these names.
            Defaults to None (every run).

    Returns:
        list[str]: ``run seed N`` of the runs that failed (their logs are
        ``<run work dir>/study.log``).

    Raises:
        StudyError: A finished or started run was made with other settings,
            an override names no entry of its config, or submitit is
            missing; a chosen seed or run the study does not have.
    """
    if launcher not in LAUNCHERS:
        raise StudyError(f'launcher must be one of {LAUNCHERS}, got '
                         f'{launcher!r}')
    specs = select_specs(study, seeds, runs)
    todo = []
    reused = 0
    for spec in specs:
        if load_result(spec) is not None:
            continue
        if reuse_root is not None and reuse_result(spec, reuse_root):
            reused += 1
            continue
        stored = osp.join(spec['work_dir'], 'study_spec.json')
        if osp.isfile(stored):
            with open(stored) as f:
                check_settings(json.load(f), spec, spec['work_dir'])
        try:  # fail before training, not an hour into the study
            cfg = run_config(spec)
            check_info_files(cfg, ('train_dataloader', 'test_dataloader'))
        except (ConfigError, DataError) as err:
            raise StudyError(f'run "{spec["run"]}": {err}') from err
        todo.append(spec)
    total = len(specs)
    how = (f'{jobs} at a time'
           if launcher == 'local' else f'a {launcher} job each')
    chosen = '' if total == len(study['specs']) else (
        f' of {len(study["specs"])} (the chosen seeds and runs)')
    print(
        f'[study] {study["name"]}: {total} runs{chosen} '
        f'({len(study["runs"])} configs x {len(study["seeds"])} seeds), '
        f'{total - len(todo) - reused} already finished, {reused} reused '
        f'from other studies; {len(todo)} to run, '
        f'{how}, {threads} thread(s) each',
        flush=True)
    for spec in todo:
        os.makedirs(spec['work_dir'], exist_ok=True)
        dump_json(
            run_settings(spec), osp.join(spec['work_dir'], 'study_spec.json'))
    if launcher == 'local':
        progress = _Progress(total, len(todo), jobs)
        _run_local(todo, progress, jobs, threads)
    else:
        progress = _Progress(total, len(todo), None)
        cluster = 'slurm' if launcher == 'slurm' else 'local'
        _run_submitit(todo, progress, threads,
                      dict(SLURM_DEFAULTS, **(slurm or {})), cluster)
    return progress.failed


def redirect_output(log: str) -> None:
    """Send this process's stdout and stderr (and its children's) to the
    end of ``log``."""
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
