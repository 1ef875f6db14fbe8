"""Loops for learning curves: a validation loop that also scores other
splits, and an epoch-based training loop that validates every N steps.

Overfitting and a loss that goes wrong look alike in a val curve: both
make the val error rise. Telling them apart needs the error on the
training samples as well, at the same checkpoints. ``SplitsValLoop`` is
mmengine's ``ValLoop`` (same hooks, same logging, same best-checkpoint
keys on the val split) that, after the val split, runs the model over each
extra split with its own dataloader and evaluator and adds their metrics
under ``<name>/<key>``, so they land in the log and ``scalars.json`` at
every validation, with ``train_iter`` (the training iterations done) to
place each validation on a curve: mmengine logs an epoch-based
validation at its epoch.

``StepValTrainLoop`` is mmengine's ``EpochBasedTrainLoop`` (epochs for the
schedules and the checkpoints) that runs the validation loop every
``val_every`` training steps instead of at epoch ends, with the random
number generators as they were before it, so that validating does not
change the training.
"""
import random
from contextlib import contextmanager
from typing import Dict, Iterator, List, Optional, Sequence, Union

import numpy as np
import torch
from mmengine.evaluator import Evaluator
from mmengine.registry import LOOPS
from mmengine.runner import EpochBasedTrainLoop, ValLoop
from mmengine.runner.amp import autocast
from torch.utils.data import DataLoader


@LOOPS.register_module()
class SplitsValLoop(ValLoop):
    """``ValLoop`` plus extra splits scored at every validation.

    The extra splits run after the val split, with the model in eval mode
    and without the iteration hooks (a visualisation hook draws val samples
    only). Their metrics join the val metrics, prefixed by the split's
    name, before ``after_val_epoch``.

    Args:
        runner (Runner): The runner.
        dataloader (DataLoader or dict): The val split's dataloader.
        evaluator (Evaluator or dict or list): The val split's evaluator.
        extra_splits (dict, optional): ``name -> dict(dataloader=...,
            evaluator=...)``, e.g. ``train=dict(dataloader=<the train
            samples through the test pipeline>, evaluator=...)``; a name
            may not contain ``/``. Defaults to None (a plain ``ValLoop``).
        fp16 (bool): Validate under autocast. Defaults to False.
    """

    def __init__(self,
                 runner,
                 dataloader: Union[DataLoader, Dict],
                 evaluator: Union[Evaluator, Dict, List],
                 extra_splits: Optional[Dict[str, dict]] = None,
                 fp16: bool = False) -> None:
        super().__init__(runner, dataloader, evaluator, fp16=fp16)
        self.extra_splits = {}
        for name, split in (extra_splits or {}).items():
            if '/' in name or not name:
                raise ValueError(f'SplitsValLoop: split name {name!r} must '
                                 f'be non-empty and without "/"')
            missing = {'dataloader', 'evaluator'} - set(split)
            if missing:
                raise KeyError(f'SplitsValLoop: extra split {name!r} needs '
                               f'{sorted(missing)}')
            loader = split['dataloader']
            if isinstance(loader, dict):
                loader = runner.build_dataloader(
                    loader, seed=runner.seed, diff_rank_seed=False)
            evaluator = split['evaluator']
            if not isinstance(evaluator, Evaluator):
                evaluator = runner.build_evaluator(evaluator)
            if hasattr(loader.dataset, 'metainfo'):
                evaluator.dataset_meta = loader.dataset.metainfo
            self.extra_splits[name] = (loader, evaluator)

    def run(self) -> dict:
        """Validate on the val split, then score every extra split."""
        self.runner.call_hook('before_val')
        self.runner.call_hook('before_val_epoch')
        self.runner.model.eval()
        self.val_loss.clear()
        for idx, data_batch in enumerate(self.dataloader):
            self.run_iter(idx, data_batch)
        metrics = self.evaluator.evaluate(len(self.dataloader.dataset))
        for name, (loader, evaluator) in self.extra_splits.items():
            metrics.update({
                f'{name}/{key}': value
                for key, value in self.score(loader, evaluator).items()
            })
        metrics['train_iter'] = self.runner.iter
        self.runner.call_hook('after_val_epoch', metrics=metrics)
        self.runner.call_hook('after_val')
        return metrics

    @torch.no_grad()
    def score(self, loader: DataLoader, evaluator: Evaluator) -> dict:
        """Metrics of the model on one extra split."""
        for data_batch in loader:
            with autocast(enabled=self.fp16):
                outputs = self.runner.model.val_step(data_batch)
            evaluator.process(data_samples=outputs, data_batch=data_batch)
        return evaluator.evaluate(len(loader.dataset))


@contextmanager
def preserved_rng() -> Iterator[None]:
    """Restore Python's, NumPy's and torch's (CPU and CUDA) generators on
    exit, whatever the body drew from them."""
    py_state, np_state = random.getstate(), np.random.get_state()
    devices = list(range(torch.cuda.device_count()))
    with torch.random.fork_rng(devices=devices):
        yield
    random.setstate(py_state)
    np.random.set_state(np_state)


@LOOPS.register_module()
class StepValTrainLoop(EpochBasedTrainLoop):
    """``EpochBasedTrainLoop`` that validates every ``val_every`` steps.

    After each training step whose count (``runner.iter``, the steps done)
    is a multiple of ``val_every``, the runner's validation loop runs, under
    :func:`preserved_rng` and with the model put back in training mode, so a
    run trains the same with or without it. The epoch-end validations of
    the parent are off; the schedules, checkpoints and resuming stay
    epoch-based. Use :class:`SplitsValLoop` as the validation loop: it logs
    ``train_iter``, which places each validation on a curve (several of
    them share one epoch).

    Args:
        runner (Runner): The runner.
        dataloader (DataLoader or dict): The training dataloader.
        max_epochs (int): Total training epochs.
        val_every (int): Steps between validations.
        **kwargs: The rest of ``EpochBasedTrainLoop``'s arguments;
            ``val_begin`` and ``val_interval`` are not used.
    """

    def __init__(self, runner, dataloader: Union[DataLoader, Dict],
                 max_epochs: int, val_every: int, **kwargs) -> None:
        if not isinstance(val_every, int) or val_every < 1:
            raise ValueError(f'StepValTrainLoop: val_every must be a '
                             f'positive integer, got {val_every!r}')
        kwargs.update(val_begin=max_epochs + 1)  # no epoch-end validation
        super().__init__(runner, dataloader, max_epochs, **kwargs)
        self.val_every = val_every

    def run_iter(self, idx: int, data_batch: Sequence[dict]) -> None:
        """One training step, then the validation if it is due."""
        super().run_iter(idx, data_batch)
        if self.runner.val_loop is not None and (self._iter % self.val_every
                                                 == 0):
            with preserved_rng():
                self.runner.val_loop.run()
            self.runner.model.train()
