"""Run a study (configs x seeds at one budget) and tabulate mean and spread.

    python tools/study.py STUDY [--jobs N] [--threads T] [--work-dir D]
                          [--cfg-options k=v ...] [--report-only]
                          [--no-reuse] [--launcher {local,slurm,...}]
                          [--partition P --gpus G --cpus C --time MIN
                           --mem GB --slurm-extra k=v ...]

A study file is a small Python file under ``configs/studies/``, read with
mmengine's ``Config`` (so it may inherit ``_base_``). It defines

- ``title`` (str): the table's heading;
- ``runs`` (list of dict): ``name`` (the table row), ``config`` (a path;
  like the other tools, this one runs from the repository root) and
  optionally ``cfg_options`` (dict, dotted
  keys as ``--cfg-options``) for this run only;
- ``seeds`` (list of int): each run trains once per seed
  (``randomness.seed``);
- ``cfg_options`` (dict): the budget and anything else every run shares,
  e.g. ``{'train_cfg.max_epochs': 3, 'param_scheduler.1.milestones': [2]}``;
- optionally ``subsets`` (metric groups to tabulate: ``''`` for all
  samples, ``'dynamic'``, ``'moving_objects'``, ...; default: every group
  the metric reported), ``metrics`` (default Abs Rel, Sq Rel, RMSE, a1) and
  ``claims`` (list of dict: ``claim``, ``better``, ``worse`` (run names),
  ``subset``, ``metric``, optional ``protocol``), each judged *held*, *not
  held* or *within the spread* from the seeds' min-max ranges, and
  *held (paired)*, *not held (paired)* or *mixed (paired)* from the
  per-seed differences;
- optionally ``eval_every`` (int): each run evaluates the test split every
  that many training steps, for learning curves.

Every run trains with the Runner set-up of ``tools/train.py``
(:func:`projects.bevscope.utils.runner_config`; validation during training
is switched off unless ``eval_every`` asks for it; the initial weights are
drawn per module name, :class:`~projects.bevscope.engine.hooks.
PairedInitHook`, so that one seed starts every variant's shared modules
alike) and is then evaluated on the test split as by ``tools/test.py``, in
a process of its own (``--threads`` OpenMP threads), ``--jobs`` of them at
a time, or (``--launcher slurm``) each as a Slurm job submitted through
submitit. Each finished run writes
``WORK_DIR/results/<run>_seed<N>.json`` (settings, times, every metric); a
run with its JSON is not run again, an interrupted one resumes from its last
checkpoint, and a run that another study in the same parent folder already
finished with identical settings (config, overrides, seed) is copied from
there rather than trained twice (``--no-reuse`` turns that off). The table,
``WORK_DIR/<study>.md``, gives per run and seed set the mean, the sample
standard deviation (n - 1) and the min-max range, per metric group (all
samples, dynamic subset, moving objects, dense GT where the metric reports
it, NuScenesMetric's mAP and NDS where the run evaluates detection) and
protocol (median scaling, scale-aware); with ``eval_every``,
``WORK_DIR/<study>_curves.md`` and ``_curves.png`` beside it give Abs Rel
at every validation; ``--report-only`` rebuilds them from the JSONs without
training and prints the table.
"""
import argparse
import copy
import glob
import json
import os
import os.path as osp
import re
import shlex
import statistics
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Dict, List, Optional, Sequence

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:  # so that custom_imports finds projects.bevscope
    sys.path.insert(0, ROOT)

# isort: off
import projects.bevscope  # noqa: E402,F401 (first: its warning filters)
from mmengine.config import Config, DictAction  # noqa: E402

from projects.bevscope.utils.fileio import atomic_open  # noqa: E402
# isort: on

#: Metric names that improve downwards; the others (a1, a2, a3) upwards.
LOWER_IS_BETTER = ('abs_rel', 'sq_rel', 'rmse', 'rmse_log')
#: Column headers of the metric names the metric reports.
METRIC_NAMES = {
    'abs_rel': 'Abs Rel',
    'sq_rel': 'Sq Rel',
    'rmse': 'RMSE',
    'rmse_log': 'RMSE log',
    'a1': 'a1',
    'a2': 'a2',
    'a3': 'a3',
    'mAP': 'mAP',
    'NDS': 'NDS'
}
#: Detection metrics NuScenesMetric reports (``NuScenes metric/<pred
#: key>_NuScenes/mAP``), tabulated as the group ``detection``.
DET_METRICS = ('mAP', 'NDS')
DET_PREFIX = 'NuScenes metric/'
#: Scaling protocols: key prefix -> table heading.
PROTOCOLS = {'median': 'median scaling', 'scale_aware': 'scale-aware'}
#: Headings of the metric groups SurroundDepthMetric reports.
GROUP_NAMES = {
    '': 'All samples',
    'dynamic': 'Dynamic subset',
    'moving_objects': 'Moving objects',
    'dense': 'All samples, dense GT',
    'dense/dynamic': 'Dynamic subset, dense GT',
    'dense/moving_objects': 'Moving objects, dense GT',
    'detection': 'Detection (NuScenesMetric, all classes)'
}
PREFIX = 'depth/'
#: How the runs' initial weights are drawn: every module from a generator
#: seeded by (seed, its name), so that one seed starts every variant's shared
#: modules alike (``PairedInitHook``).
INIT = 'by_name'
#: ``--launcher`` choices (:func:`run_study`).
LAUNCHERS = ('local', 'slurm', 'submitit-local')
#: The resources of a Slurm job (one run): partition (None: the cluster's
#: default), GPUs (one run is one process, so 0 or 1), CPUs, time limit in
#: minutes, memory in GB, further ``#SBATCH`` options.
SLURM_DEFAULTS = dict(
    partition=None, gpus=1, cpus=4, time=240, mem=32, extra=None)
#: The keys of a run's settings (:func:`_settings`).
SETTINGS = ('config', 'cfg_options', 'init', 'eval_every')


class StudyError(ValueError):
    """A study file or result that cannot be used, said in one line."""


# ----------------------------------------------------------------------
# the study file
# ----------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (tuples become lists)."""
    return json.loads(json.dumps(value))


def _slug(name: str) -> str:
    """A file-name-safe form of a run name."""
    return re.sub(r'[^A-Za-z0-9.+-]+', '_', name).strip('_')


def load_study(path: str,
               work_dir: Optional[str] = None,
               cfg_options: Optional[Dict[str, Any]] = None) -> dict:
    """Read and check a study file; expand it into one spec per run.

    Args:
        path (str): The study file.
        work_dir (str, optional): Where the runs and the table go. Defaults
            to ``work_dirs/studies/<study file name>``.
        cfg_options (dict, optional): Overrides added to every run after
            the study's own. Defaults to None.

    Returns:
        dict: ``name``, ``path``, ``title``, ``work_dir``, ``runs`` (the
        study's run entries), ``seeds``, ``cfg_options`` (shared, the
        study's and ``cfg_options``), ``extra_options`` (``cfg_options``),
        ``work_dir_option`` (``work_dir``),
        ``subsets``, ``metrics``, ``claims``, ``eval_every`` and ``specs``,
        one dict per run and seed, seed-major (every run's first seed, then
        every run's second, ...): ``run``, ``seed``, ``config``,
        ``cfg_options`` (all overrides, seed included), ``init``,
        ``eval_every`` (where the study sets it), ``work_dir``, ``result``.

    Raises:
        StudyError: A missing file or entry, a duplicate run name, a config
            that does not exist, a claim naming an unknown run or metric, or
            an ``eval_every`` that is not a positive integer.
    """
    if not osp.isfile(path):
        raise StudyError(f'study file not found: {path}')
    try:
        cfg = Config.fromfile(path).to_dict()
    except Exception as err:
        raise StudyError(f'cannot parse study {path}: '
                         f'{type(err).__name__}: {err}') from err
    for key in ('title', 'runs', 'seeds'):
        if key not in cfg:
            raise StudyError(f'{path}: no `{key}`')
    name = osp.splitext(osp.basename(path))[0]
    given_work_dir = work_dir
    work_dir = osp.abspath(work_dir or osp.join('work_dirs', 'studies', name))
    seeds = list(cfg['seeds'])
    if not seeds or len(set(seeds)) != len(seeds) or not all(
            isinstance(s, int) for s in seeds):
        raise StudyError(f'{path}: `seeds` must be distinct integers, got '
                         f'{cfg["seeds"]}')
    shared = dict(cfg.get('cfg_options', {}), **(cfg_options or {}))
    runs, specs = [], []
    for i, run in enumerate(cfg['runs']):
        if not isinstance(run, dict) or not {'name', 'config'} <= set(run):
            raise StudyError(f'{path}: runs[{i}] needs `name` and `config`')
        if any(r['name'] == run['name'] for r in runs):
            raise StudyError(f'{path}: run name "{run["name"]}" appears '
                             'twice')
        if not osp.isfile(run['config']):
            raise StudyError(f'{path}: run "{run["name"]}": config not '
                             f'found: {run["config"]}')
        unknown = set(run) - {'name', 'config', 'cfg_options'}
        if unknown:
            raise StudyError(f'{path}: run "{run["name"]}": unknown keys '
                             f'{sorted(unknown)}')
        runs.append(run)
        for seed in seeds:
            stem = f'{_slug(run["name"])}_seed{seed}'
            options = dict(shared, **run.get('cfg_options', {}))
            options['randomness.seed'] = seed
            specs.append(
                dict(
                    study=name,
                    run=run['name'],
                    seed=seed,
                    config=run['config'],
                    cfg_options=_plain(options),
                    init=INIT,
                    work_dir=osp.join(work_dir, _slug(run['name']),
                                      f'seed{seed}'),
                    result=osp.join(work_dir, 'results', f'{stem}.json')))
    metrics = list(cfg.get('metrics', ['abs_rel', 'sq_rel', 'rmse', 'a1']))
    for metric in metrics:
        if metric not in METRIC_NAMES:
            raise StudyError(f'{path}: unknown metric "{metric}"; choose '
                             f'from {list(METRIC_NAMES)}')
    eval_every = cfg.get('eval_every')
    if eval_every is not None and (not isinstance(eval_every, int)
                                   or isinstance(eval_every, bool)
                                   or eval_every < 1):
        raise StudyError(f'{path}: `eval_every` must be a positive number '
                         f'of training steps, got {eval_every!r}')
    if eval_every is not None:
        for spec in specs:
            spec['eval_every'] = eval_every
    # Seed-major: every run's first seed, then every run's second, ...: a
    # study stopped half-way (or still running) already holds complete pairs.
    specs.sort(key=lambda spec: seeds.index(spec['seed']))
    claims = list(cfg.get('claims', []))
    names = [run['name'] for run in runs]
    for i, claim in enumerate(claims):
        missing = {'claim', 'better', 'worse', 'subset', 'metric'} - set(claim)
        if missing:
            raise StudyError(f'{path}: claims[{i}] has no {sorted(missing)}')
        for side in ('better', 'worse'):
            if claim[side] not in names:
                raise StudyError(f'{path}: claims[{i}].{side} names no run: '
                                 f'"{claim[side]}" (runs: {names})')
        if claim['metric'] not in METRIC_NAMES:
            raise StudyError(f'{path}: claims[{i}]: unknown metric '
                             f'"{claim["metric"]}"')
        if claim.get('protocol', 'median') not in PROTOCOLS:
            raise StudyError(f'{path}: claims[{i}]: protocol must be one of '
                             f'{list(PROTOCOLS)}')
    return dict(
        name=name,
        path=path,
        title=cfg['title'],
        work_dir=work_dir,
        runs=runs,
        seeds=seeds,
        cfg_options=_plain(shared),
        extra_options=_plain(cfg_options or {}),
        work_dir_option=given_work_dir,
        subsets=cfg.get('subsets'),
        metrics=metrics,
        claims=claims,
        eval_every=eval_every,
        specs=specs)


def _settings(spec: dict) -> dict:
    """What makes two runs the same run: config, overrides, how the weights
    are initialised, and the validation interval (where there is one)."""
    return {key: spec[key] for key in SETTINGS if key in spec}


def _check_same(stored: dict, spec: dict, where: str) -> None:
    """Raise if a stored result or work dir was made with other settings."""
    old, new = _settings(stored), _settings(spec)
    if old == new:
        return
    old_options, new_options = old.pop('cfg_options'), new.pop('cfg_options')
    diff = [
        f'{k}: {old.get(k, "<unset>")} -> {new.get(k, "<unset>")}'
        for k in SETTINGS if old.get(k) != new.get(k)
    ] + [
        f'{k}: {old_options.get(k, "<unset>")} -> '
        f'{new_options.get(k, "<unset>")}'
        for k in sorted(set(old_options) | set(new_options))
        if old_options.get(k) != new_options.get(k)
    ]
    raise StudyError(f'{where} was made with other settings ('
                     f'{"; ".join(diff)}); delete it to run again')


def load_result(spec: dict) -> Optional[dict]:
    """The finished run's JSON, or None when it has not finished.

    Raises:
        StudyError: The JSON is unreadable or was made with other settings.
    """
    if not osp.isfile(spec['result']):
        return None
    try:
        with open(spec['result']) as f:
            result = json.load(f)
    except (OSError, ValueError) as err:
        raise StudyError(f'cannot read {spec["result"]}: {err}') from err
    _check_same(result, spec, spec['result'])
    return result


def _dump_atomic(obj: Any, path: str) -> None:
    """Write JSON to a temporary file beside ``path``, then rename."""
    _write_atomic(json.dumps(obj, indent=1), path)


def _write_atomic(text: str, path: str) -> None:
    """Write text to a temporary file beside ``path``, then rename
    (:func:`projects.bevscope.utils.fileio.atomic_open`)."""
    os.makedirs(osp.dirname(osp.abspath(path)), exist_ok=True)
    with atomic_open(path, 'w') as f:
        f.write(text)


# ----------------------------------------------------------------------
# one run (in a process of its own)
# ----------------------------------------------------------------------
def run_config(spec: dict):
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
    import projects.bevscope.utils as bevscope_utils
    args = argparse.Namespace(
        config=spec['config'],
        cfg_options=spec['cfg_options'],
        work_dir=spec['work_dir'],
        launcher='none',
        local_rank=0)
    cfg = bevscope_utils.runner_config(args)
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
    from projects.bevscope.visualization.curves import read_val_records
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
    from mmengine.runner import Runner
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
    _dump_atomic(
        dict(
            _settings(spec),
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


# ----------------------------------------------------------------------
# the study
# ----------------------------------------------------------------------
def _fmt_time(seconds: float) -> str:
    """Seconds as ``42 s`` or ``6.5 min``."""
    if seconds < 90:
        return f'{seconds:.0f} s'
    return f'{seconds / 60:.1f} min'


def _same_run(a: dict, b: dict) -> bool:
    """Whether two settings describe the same training (config file, every
    override, seed included, the initialisation and the validation
    interval)."""
    a, b = _settings(a), _settings(b)
    return osp.realpath(a.pop('config')) == osp.realpath(
        b.pop('config')) and (a == b)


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
        if 'reused_from' in other or not _same_run(other, spec):
            continue
        _dump_atomic(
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
    """The command line that trains and evaluates one run (this tool's
    ``--run-one``); with ``log``, its output goes there."""
    command = [
        sys.executable,
        osp.abspath(__file__), '--run-one',
        json.dumps(spec)
    ]
    return command + (['--log', log] if log else [])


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
    env = dict(
        os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))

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
            name=f'{spec["study"]}:{_slug(spec["run"])}:seed{spec["seed"]}',
            timeout_min=slurm['time'],
            cpus_per_task=slurm['cpus'],
            gpus_per_node=slurm['gpus'],
            mem_gb=slurm['mem'],
            slurm_partition=slurm['partition'],
            slurm_additional_parameters=dict(slurm['extra'] or {}))
        log = osp.join(spec['work_dir'], 'study.log')
        command = [
            'env', f'OMP_NUM_THREADS={threads}', f'MKL_NUM_THREADS={threads}'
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
              slurm: Optional[Dict[str, Any]] = None) -> List[str]:
    """Train and evaluate every run of the study that has not finished.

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

    Returns:
        list[str]: ``run seed N`` of the runs that failed (their logs are
        ``<run work dir>/study.log``).

    Raises:
        StudyError: A finished or started run was made with other settings,
            an override names no entry of its config, or submitit is
            missing.
    """
    import projects.bevscope.utils as bevscope_utils
    if launcher not in LAUNCHERS:
        raise StudyError(f'launcher must be one of {LAUNCHERS}, got '
                         f'{launcher!r}')
    specs = study['specs']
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
                _check_same(json.load(f), spec, spec['work_dir'])
        try:  # fail before training, not an hour into the study
            cfg = run_config(spec)
            bevscope_utils.check_info_files(
                cfg, ('train_dataloader', 'test_dataloader'))
        except (bevscope_utils.ConfigError, bevscope_utils.DataError) as err:
            raise StudyError(f'run "{spec["run"]}": {err}') from err
        todo.append(spec)
    total = len(specs)
    how = (f'{jobs} at a time'
           if launcher == 'local' else f'a {launcher} job each')
    print(
        f'[study] {study["name"]}: {total} runs ({len(study["runs"])} '
        f'configs x {len(study["seeds"])} seeds), '
        f'{total - len(todo) - reused} already finished, {reused} reused '
        f'from other studies; {len(todo)} to run, '
        f'{how}, {threads} thread(s) each',
        flush=True)
    for spec in todo:
        os.makedirs(spec['work_dir'], exist_ok=True)
        _dump_atomic(
            _settings(spec), osp.join(spec['work_dir'], 'study_spec.json'))
    if launcher == 'local':
        progress = _Progress(total, len(todo), jobs)
        _run_local(todo, progress, jobs, threads)
    else:
        progress = _Progress(total, len(todo), None)
        cluster = 'slurm' if launcher == 'slurm' else 'local'
        _run_submitit(todo, progress, threads,
                      dict(SLURM_DEFAULTS, **(slurm or {})), cluster)
    return progress.failed


# ----------------------------------------------------------------------
# the table
# ----------------------------------------------------------------------
def parse_key(key: str, cam_names: Sequence[str]) -> Optional[tuple]:
    """Split a metric key into (group, protocol, metric).

    ``depth/scale_aware/dynamic/abs_rel`` -> ``('dynamic', 'scale_aware',
    'abs_rel')``; ``depth/abs_rel`` -> ``('', 'median', 'abs_rel')``;
    ``NuScenes metric/pred_instances_3d_NuScenes/mAP`` -> ``('detection',
    'median', 'mAP')`` (per-class APs and errors are not tabulated).

    Args:
        key (str): A key of the test metrics.
        cam_names (Sequence[str]): Camera names; per-camera keys give None.

    Returns:
        tuple, optional: None for a key that is not a depth metric of a
        whole group (another metric, a camera row, an unknown name).
    """
    if key.startswith(DET_PREFIX):  # one prediction key, whole dataset
        name = key.rsplit('/', 1)[-1]
        return (
            'detection', 'median',
            name) if key.count('/') == 2 and (name in DET_METRICS) else None
    if not key.startswith(PREFIX):
        return None
    parts = key[len(PREFIX):].split('/')
    protocol = 'median'
    if parts[0] == 'scale_aware':
        protocol, parts = 'scale_aware', parts[1:]
    if not parts or parts[-1] not in METRIC_NAMES:
        return None
    if any(part in cam_names for part in parts[:-1]):
        return None
    return '/'.join(parts[:-1]), protocol, parts[-1]


def summarize(values: Sequence[float]) -> dict:
    """Mean, sample standard deviation (n - 1; None for n = 1), min, max."""
    return dict(
        n=len(values),
        mean=statistics.mean(values),
        std=statistics.stdev(values) if len(values) > 1 else None,
        min=min(values),
        max=max(values))


def format_cell(stats: Optional[dict]) -> str:
    """``mean ± std [min, max]``, 3 decimals; ``-`` where nothing is."""
    if stats is None:
        return '-'
    std = '-' if stats['std'] is None else f'{stats["std"]:.3f}'
    return (f'{stats["mean"]:.3f} ± {std} '
            f'[{stats["min"]:.3f}, {stats["max"]:.3f}]')


def judge(better: dict, worse: dict, metric: str) -> str:
    """Whether a claim "``better`` beats ``worse``" held over the seeds.

    Held: every seed of ``better`` beats every seed of ``worse`` (the two
    min-max ranges do not overlap, ``better``'s on the good side). Not held:
    the ranges do not overlap, the other way round. Otherwise within the
    spread (seed-to-seed variation is as large as the difference).

    Args:
        better (dict): :func:`summarize` of the run said to be better.
        worse (dict): :func:`summarize` of the run said to be worse.
        metric (str): The metric name (sets the direction).

    Returns:
        str: 'held', 'not held', 'within the spread', or 'not measured
        (fewer than 2 seeds)'.
    """
    if better['n'] < 2 or worse['n'] < 2:
        return 'not measured (fewer than 2 seeds)'
    if metric in LOWER_IS_BETTER:
        held = better['max'] < worse['min']
        reversed_ = worse['max'] < better['min']
    else:
        held = better['min'] > worse['max']
        reversed_ = worse['min'] > better['max']
    if held:
        return 'held'
    if reversed_:
        return 'not held'
    return 'within the spread'


def collect(study: dict) -> dict:
    """Per run, group, protocol and metric: the seeds' values.

    Returns:
        dict: ``values`` (run -> (group, protocol, metric) -> list of
        floats in seed order), ``by_seed`` (run -> (group, protocol,
        metric) -> seed -> float), ``curves`` (run -> (group, protocol,
        metric) -> seed -> (iterations, values): the validations of a study
        with ``eval_every`` and the final test), ``results`` (the loaded
        JSONs), ``missing`` (``run seed N`` not finished).
    """
    names = [run['name'] for run in study['runs']]
    values: Dict[str, Dict[tuple, List[float]]] = {n: {} for n in names}
    by_seed: Dict[str, Dict[tuple, Dict[int, float]]] = {n: {} for n in names}
    curves: Dict[str, Dict[tuple, Dict[int, tuple]]] = {n: {} for n in names}
    results, missing = [], []
    for spec in study['specs']:
        result = load_result(spec)
        if result is None:
            missing.append(f'{spec["run"]} seed {spec["seed"]}')
            continue
        results.append(result)
        cams = result.get('cam_names', [])
        for key, value in result['metrics'].items():
            parsed = parse_key(key, cams)
            if parsed is not None:
                values[spec['run']].setdefault(parsed, []).append(value)
                by_seed[spec['run']].setdefault(parsed,
                                                {})[spec['seed']] = value
        if 'curve' not in result:
            continue
        points = {p['iter']: p['metrics'] for p in result['curve']}
        points.setdefault(result['iters'], result['metrics'])
        for at in sorted(points):
            for key, value in points[at].items():
                parsed = parse_key(key, cams)
                if parsed is None:
                    continue
                iters, vals = curves[spec['run']].setdefault(
                    parsed, {}).setdefault(spec['seed'], ([], []))
                iters.append(at)
                vals.append(value)
    return dict(
        values=values,
        by_seed=by_seed,
        curves=curves,
        results=results,
        missing=missing)


def paired(better: Dict[int, float], worse: Dict[int, float]) -> List[float]:
    """Per seed that both runs finished, in seed order: worse - better."""
    return [worse[s] - better[s] for s in sorted(set(better) & set(worse))]


def judge_paired(diffs: Sequence[float], metric: str) -> str:
    """Whether a claim held on every seed, each seed's runs compared.

    With one seed, every variant starts its shared modules from the same
    weights and sees the training samples in the same order
    (docs/studies.md), so the difference of the two runs of one seed
    cancels that seed's share of the noise.

    Args:
        diffs (Sequence[float]): :func:`paired` (worse - better).
        metric (str): The metric name (sets the claimed sign: positive for
            a metric that improves downwards, negative otherwise).

    Returns:
        str: 'held (paired)' when every difference has the claimed sign,
        'not held (paired)' when every one has the other sign, else
        'mixed (paired)'; 'not measured (fewer than 2 paired seeds)'.
    """
    if len(diffs) < 2:
        return 'not measured (fewer than 2 paired seeds)'
    sign = 1 if metric in LOWER_IS_BETTER else -1
    if all(d * sign > 0 for d in diffs):
        return 'held (paired)'
    if all(d * sign < 0 for d in diffs):
        return 'not held (paired)'
    return 'mixed (paired)'


def format_diffs(diffs: Sequence[float]) -> str:
    """``mean [min, max]`` of paired differences, signed, 3 decimals."""
    if not diffs:
        return '-'
    return (f'{statistics.mean(diffs):+.3f} '
            f'[{min(diffs):+.3f}, {max(diffs):+.3f}]')


def _options_text(options: Dict[str, Any]) -> str:
    return ' '.join(f'{k}={json.dumps(v, separators=(",", ":"))}'
                    for k, v in options.items()) or '-'


def _eval_text(study: dict) -> str:
    """``, the test split evaluated every N steps`` or nothing."""
    every = study.get('eval_every')
    return '' if every is None else (
        f', the test split evaluated every {every} steps')


def _command(study: dict) -> str:
    """The command line that runs the study, extra overrides included."""
    words = ['python', 'tools/study.py', study['path']]
    if study['work_dir_option']:
        words += ['--work-dir', study['work_dir_option']]
    if study['extra_options']:
        words.append('--cfg-options')
        words += [
            f'{k}={v if isinstance(v, str) else json.dumps(v)}'
            for k, v in study['extra_options'].items()
        ]
    return ' '.join(shlex.quote(word) for word in words)


def build_report(study: dict, data: Optional[dict] = None) -> str:
    """The study's Markdown: settings, one table per group and protocol,
    the claims, a link to the learning curves where there are some.

    Args:
        study (dict): The output of :func:`load_study`.
        data (dict, optional): :func:`collect` of it. Defaults to None
            (collected here).

    Raises:
        StudyError: No run of the study has finished.
    """
    data = collect(study) if data is None else data
    if not data['results']:
        raise StudyError(f'no run of {study["path"]} has finished (no '
                         f'JSON in {osp.join(study["work_dir"], "results")})')
    values = data['values']
    groups = _groups(study, {key[0] for run in values.values() for key in run})
    seconds = [r['train_seconds'] + r['test_seconds'] for r in data['results']]
    iters = sorted({r['iters'] for r in data['results']})
    threads = sorted({str(r.get('threads')) for r in data['results']})
    lines = [
        f'# {study["title"]}', '',
        f'`{_command(study)}` (the table alone: add `--report-only`).', '',
        f'Seeds {", ".join(map(str, study["seeds"]))} (`randomness.seed`); '
        f'every run: `{_options_text(study["cfg_options"])}`; '
        f'{"/".join(map(str, iters))} training steps per run'
        f'{_eval_text(study)}; initial weights drawn per module name '
        '(one seed starts every run\'s shared modules alike). '
        f'{len(data["results"])} of {len(study["specs"])} runs finished, '
        f'{statistics.mean(seconds):.0f} s each on average (train + test, '
        f'{"/".join(threads)} thread(s) per run).'
    ]
    if data['missing']:
        lines.append(f'Not finished: {", ".join(data["missing"])}.')
    lines += [
        '', 'Each cell: mean ± sample standard deviation (n - 1) '
        '[min, max] over the seeds.', '', '| run | config | own options |',
        '|---|---|---|'
    ]
    for run in study['runs']:
        lines.append(f'| {run["name"]} | `{run["config"]}` | '
                     f'{_options_text(run.get("cfg_options", {}))} |')
    for group in groups:
        metrics = list(DET_METRICS) if group == 'detection' else (
            study['metrics'])
        arrows = {m: '↓' if m in LOWER_IS_BETTER else '↑' for m in metrics}
        for protocol, protocol_name in PROTOCOLS.items():
            rows = []
            for run in study['runs']:
                run_values = values[run['name']]
                cells = [
                    run_values.get((group, protocol, metric))
                    for metric in metrics
                ]
                if not any(cells):
                    continue
                seeds = max(len(c) for c in cells if c)
                rows.append(f'| {run["name"]} | {seeds} | ' + ' | '.join(
                    format_cell(summarize(c) if c else None)
                    for c in cells) + ' |')
            if not rows:
                continue
            heading = GROUP_NAMES.get(group, group)
            if group != 'detection':
                heading = f'{heading}, {protocol_name}'
            lines += [
                '', f'## {heading}', '', '| run | seeds | ' +
                ' | '.join(f'{METRIC_NAMES[m]} {arrows[m]}'
                           for m in metrics) + ' |',
                '|---|---|' + '---|' * len(metrics), *rows
            ]
    if study['claims']:
        lines += [
            '', '## Claims', '',
            'Held: every seed of the first run beats every seed of the '
            'second; not held: the reverse; otherwise within the spread. '
            'Paired: the difference (second - first) of the two runs of '
            'each seed, mean [min, max] over the seeds; held (paired) when '
            'every seed\'s has the claimed sign, not held (paired) when '
            'every one has the other, mixed otherwise.', '',
            '| claim | compared | metric | means | verdict | paired '
            'difference | paired verdict |', '|---|---|---|---|---|---|---|'
        ]
        for claim in study['claims']:
            verdicts = judge_claim(claim, data)
            lines.append(f'| {claim["claim"]} | {claim["better"]} vs '
                         f'{claim["worse"]} | {_claim_where(claim)} | '
                         f'{verdicts["means"]} | {verdicts["verdict"]} | '
                         f'{verdicts["paired_diff"]} | '
                         f'{verdicts["paired"]} |')
    if any(data['curves'].values()):
        stem = study['name']
        lines += [
            '', '## Learning curves', '',
            f'Abs Rel every {study["eval_every"]} steps (`eval_every`), per '
            f'metric group and protocol, and the claims\' paired '
            f'differences at each: [{stem}_curves.md]({stem}_curves.md).', '',
            f'![Abs Rel against training steps]({stem}_curves.png)'
        ]
    return '\n'.join(lines) + '\n'


def _claim_key(claim: dict) -> tuple:
    """(group, protocol, metric) of a claim."""
    return claim['subset'], claim.get('protocol', 'median'), claim['metric']


def _claim_where(claim: dict) -> str:
    """A claim's metric, group and protocol in words."""
    group, protocol, metric = _claim_key(claim)
    where = f'{METRIC_NAMES[metric]}, {GROUP_NAMES.get(group, group)}'
    if group != 'detection':
        where += f', {PROTOCOLS[protocol]}'
    return where


def judge_claim(claim: dict, data: dict) -> dict:
    """A claim's means and verdicts from :func:`collect`'s data.

    Returns:
        dict: ``means`` ('better vs worse' means), ``verdict``
        (:func:`judge`), ``paired_diff`` (:func:`format_diffs`) and
        ``paired`` (:func:`judge_paired`); ``'-'`` and 'not measured (no
        results)' where a side has none.
    """
    key = _claim_key(claim)
    sides = [data['values'][claim[s]].get(key) for s in ('better', 'worse')]
    if not all(sides):
        none = 'not measured (no results)'
        return dict(means='-', verdict=none, paired_diff='-', paired=none)
    better, worse = map(summarize, sides)
    diffs = paired(*(data['by_seed'][claim[s]][key]
                     for s in ('better', 'worse')))
    return dict(
        means=f'{better["mean"]:.3f} vs {worse["mean"]:.3f}',
        verdict=judge(better, worse, claim['metric']),
        paired_diff=format_diffs(diffs),
        paired=judge_paired(diffs, claim['metric']))


def _groups(study: dict, present: set) -> List[str]:
    """The metric groups to tabulate: the study's ``subsets`` or every
    group reported, the known ones first."""
    known = [g for g in GROUP_NAMES if g in present]
    return study['subsets'] if study['subsets'] is not None else (
        known + sorted(present - set(known)))


def _curve_panels(study: dict, data: dict, metric: str) -> Dict[str, dict]:
    """Heading -> run -> one (iterations, values) curve per seed, for each
    group and protocol with curves of ``metric``."""
    import numpy as np
    present = {key[0] for run in data['curves'].values() for key in run}
    panels = {}
    for group in _groups(study, present):
        for protocol, protocol_name in PROTOCOLS.items():
            runs = {}
            for run in study['runs']:
                seeds = data['curves'][run['name']].get(
                    (group, protocol, metric), {})
                if seeds:
                    runs[run['name']] = [
                        (np.array(it, dtype=float), np.array(v, dtype=float))
                        for it, v in (seeds[s] for s in sorted(seeds))
                    ]
            if runs:
                heading = GROUP_NAMES.get(group, group)
                if group != 'detection':
                    heading = f'{heading}, {protocol_name}'
                panels[heading] = runs
    return panels


def build_curves_report(study: dict, data: dict) -> str:
    """The learning curves' Markdown: Abs Rel per validation (a table per
    group and protocol), then each claim's paired differences per
    validation."""
    from projects.bevscope.visualization.curves import curve_table
    lines = [
        f'# {study["title"]}: learning curves', '',
        f'The test split evaluated every {study["eval_every"]} training '
        f'steps and at the end (`{_command(study)}`); each cell: mean '
        '[min, max] over the seeds at the steps all of them reached. '
        f'Back to the table: [{study["name"]}.md]({study["name"]}.md).', '',
        f'![Abs Rel against training steps]({study["name"]}_curves.png)'
    ]
    for heading, runs in _curve_panels(study, data, 'abs_rel').items():
        lines += ['', f'## Abs Rel ↓, {heading}', '', curve_table(runs)]
    if study['claims']:
        lines += [
            '', '## Claims over training', '',
            'Per validation: each run\'s mean over the seeds, the paired '
            'difference (second - first; seeds both runs reached) and its '
            'verdict.'
        ]
    for claim in study['claims']:
        key = _claim_key(claim)
        sides = [
            data['curves'][claim[s]].get(key, {}) for s in ('better', 'worse')
        ]
        at = [{
            seed: dict(zip(*points))
            for seed, points in side.items()
        } for side in sides]
        steps = sorted(
            {i
             for side in at
             for points in side.values()
             for i in points})
        lines += [
            '', f'### {claim["claim"]}', '',
            f'{claim["better"]} vs {claim["worse"]}, {_claim_where(claim)}',
            '', '| iteration | means | paired difference | paired verdict |',
            '|---|---|---|---|'
        ]
        for step in steps:
            values = [{
                s: p[step]
                for s, p in side.items() if step in p
            } for side in at]
            if not all(values):
                continue
            diffs = paired(*values)
            means = ' vs '.join(f'{statistics.mean(v.values()):.3f}'
                                for v in values)
            lines.append(f'| {step} | {means} | {format_diffs(diffs)} | '
                         f'{judge_paired(diffs, claim["metric"])} |')
    return '\n'.join(lines) + '\n'


def write_report(study: dict) -> str:
    """Write ``WORK_DIR/<study>.md`` atomically, and where the runs have
    curves ``<study>_curves.md`` and ``<study>_curves.png`` beside it
    (Abs Rel against training steps: a panel per metric group and
    protocol, each run's mean line and min-max band over the seeds);
    return the table's path."""
    data = collect(study)
    path = osp.join(study['work_dir'], f'{study["name"]}.md')
    _write_atomic(build_report(study, data), path)
    if any(data['curves'].values()):
        from projects.bevscope.visualization.curves import plot_panels
        stem = osp.join(study['work_dir'], f'{study["name"]}_curves')
        _write_atomic(build_curves_report(study, data), f'{stem}.md')
        plot_panels(
            _curve_panels(study, data, 'abs_rel'), f'{stem}.png', 'Abs Rel')
    return path


# ----------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description='Train and evaluate a study (configs x seeds) and '
        'tabulate mean and spread')
    parser.add_argument('study', nargs='?', help='study file')
    parser.add_argument(
        '--jobs', type=int, default=1, help='runs at a time (default 1)')
    parser.add_argument(
        '--threads',
        type=int,
        default=1,
        help='OpenMP threads per run (default 1, the fastest on a shared '
        'CPU)')
    parser.add_argument(
        '--work-dir',
        help='where runs, results and the table go; defaults to '
        'work_dirs/studies/<study name>')
    parser.add_argument(
        '--cfg-options',
        nargs='+',
        action=DictAction,
        help='overrides for every run, after the study\'s own (e.g. a '
        'data_root); part of each run\'s settings')
    parser.add_argument(
        '--report-only',
        action='store_true',
        help='rebuild the table from the finished runs\' JSONs and print '
        'it; train nothing')
    parser.add_argument(
        '--no-reuse',
        action='store_true',
        help='train every run even if another study beside this one (in '
        'the parent of its work dir) finished the identical run')
    parser.add_argument(
        '--launcher',
        choices=LAUNCHERS,
        default='local',
        help='local: each run a process of this machine (default); slurm: '
        'each run a Slurm job through submitit, with the resources below; '
        'submitit-local: the slurm path with submitit\'s local executor '
        '(each job a process of this machine)')
    slurm = parser.add_argument_group(
        'Slurm jobs (--launcher slurm / submitit-local), one per run')
    defaults = SLURM_DEFAULTS
    slurm.add_argument(
        '--partition', help='Slurm partition (default: the cluster\'s)')
    slurm.add_argument(
        '--gpus',
        type=int,
        default=defaults['gpus'],
        choices=(0, 1),
        help=f'GPUs per run (a run is one process; default '
        f'{defaults["gpus"]})')
    slurm.add_argument(
        '--cpus',
        type=int,
        default=defaults['cpus'],
        help=f'CPUs per run (default {defaults["cpus"]})')
    slurm.add_argument(
        '--time',
        type=int,
        default=defaults['time'],
        help=f'time limit per run in minutes (default {defaults["time"]}); '
        'a run stopped by it resumes when the study is started again')
    slurm.add_argument(
        '--mem',
        type=float,
        default=defaults['mem'],
        help=f'memory per run in GB (default {defaults["mem"]})')
    slurm.add_argument(
        '--slurm-extra',
        nargs='+',
        action=DictAction,
        metavar='KEY=VALUE',
        help='further #SBATCH options, e.g. account=lab qos=normal')
    parser.add_argument('--run-one', help=argparse.SUPPRESS)
    parser.add_argument('--log', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.run_one is None and args.study is None:
        parser.error('the study file is required')
    if args.jobs < 1 or args.threads < 1:
        parser.error('--jobs and --threads must be >= 1')
    if args.cpus < 1 or args.time < 1 or args.mem <= 0:
        parser.error('--cpus, --time and --mem must be positive')
    return args


def _redirect_output(log: str) -> None:
    """Send this process's stdout and stderr (and its children's) to the
    end of ``log``."""
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.run_one is not None:
        if args.log:
            _redirect_output(args.log)
        run_one(json.loads(args.run_one))
        return
    try:
        study = load_study(args.study, args.work_dir, args.cfg_options)
        reuse_root = None if args.no_reuse else osp.dirname(study['work_dir'])
        slurm = dict(
            partition=args.partition,
            gpus=args.gpus,
            cpus=args.cpus,
            time=args.time,
            mem=args.mem,
            extra=args.slurm_extra)
        failed = [] if args.report_only else run_study(
            study, args.jobs, args.threads, reuse_root, args.launcher, slurm)
        if failed:  # the table still shows the runs that finished
            finished = any(load_result(spec) for spec in study['specs'])
            if finished:
                print(f'[study] table: {write_report(study)}', flush=True)
            sys.exit(f'error: {len(failed)} run(s) failed: '
                     f'{", ".join(failed)} (logs: study.log in each work '
                     'dir)')
        path = write_report(study)
        if args.report_only:  # the table itself, then where it is
            with open(path, encoding='utf-8') as f:
                print(f.read(), flush=True)
        print(f'[study] table: {path}', flush=True)
    except StudyError as err:
        sys.exit(f'error: {err}')


if __name__ == '__main__':
    main()
