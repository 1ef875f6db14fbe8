"""SplitsValLoop scores the val split and every extra split separately;
StepValTrainLoop validates every N steps without changing the training."""
import random
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from mmengine.evaluator import BaseMetric, Evaluator
from mmengine.runner import EpochBasedTrainLoop
from torch.utils.data import DataLoader

from projects.bevscope.engine import SplitsValLoop, StepValTrainLoop


class MeanMetric(BaseMetric):
    """Mean of the outputs: a split's metric that names its data."""
    default_prefix = 'toy'

    def process(self, data_batch, data_samples):
        self.results.extend(float(s) for s in data_samples)

    def compute_metrics(self, results):
        return dict(mean=sum(results) / len(results), count=len(results))


class Model:
    """Doubles its input; records train/eval switches."""

    def __init__(self):
        self.calls = []

    def eval(self):
        self.calls.append('eval')

    def val_step(self, batch):
        return [2.0 * float(x) for x in batch]


class Runner(SimpleNamespace):

    def __init__(self):
        super().__init__(
            model=Model(),
            seed=0,
            iter=84,
            visualizer=SimpleNamespace(dataset_meta=None),
            hooks=[])

    def call_hook(self, name, **kwargs):
        self.hooks.append((name, kwargs))

    def build_evaluator(self, cfg):
        return Evaluator(MeanMetric(**cfg))

    def build_dataloader(self, cfg, seed=None, diff_rank_seed=False):
        return DataLoader(cfg['dataset'], batch_size=cfg['batch_size'])


def make_loop(runner, extra):
    return SplitsValLoop(
        runner,
        DataLoader([1.0, 2.0, 3.0], batch_size=2),
        Evaluator(MeanMetric()),
        extra_splits=extra)


def test_extra_splits_are_scored_on_their_own_data_and_prefixed():
    runner = Runner()
    loop = make_loop(
        runner,
        dict(
            train=dict(
                dataloader=dict(dataset=[10.0, 20.0], batch_size=1),
                evaluator=dict()),
            other=dict(
                dataloader=DataLoader([5.0], batch_size=1),
                evaluator=Evaluator(MeanMetric(prefix='p')))))
    metrics = loop.run()
    # val: 2 * mean(1, 2, 3); train: 2 * mean(10, 20); other: 2 * 5
    assert metrics == {
        'toy/mean': 4.0,
        'toy/count': 3,
        'train/toy/mean': 30.0,
        'train/toy/count': 2,
        'other/p/mean': 10.0,
        'other/p/count': 1,
        'train_iter': 84
    }
    names = [name for name, _ in runner.hooks]
    # the iteration hooks run for the val split's two batches only
    assert names.count('before_val_iter') == 2
    assert names.count('after_val_iter') == 2
    after_epoch = dict(runner.hooks)['after_val_epoch']
    assert after_epoch['metrics'] == metrics
    assert names[-2:] == ['after_val_epoch', 'after_val']
    # a second validation starts from empty results on every split
    assert loop.run() == metrics


def test_without_extra_splits_it_is_a_val_loop():
    runner = Runner()
    assert make_loop(runner, None).run() == {
        'toy/mean': 4.0,
        'toy/count': 3,
        'train_iter': 84
    }


@pytest.mark.parametrize('name,split,error', [
    ('a/b', dict(dataloader=[], evaluator={}), ValueError),
    ('', dict(dataloader=[], evaluator={}), ValueError),
    ('train', dict(dataloader=[]), KeyError),
])
def test_bad_extra_splits_are_named(name, split, error):
    with pytest.raises(error, match='SplitsValLoop'):
        make_loop(Runner(), {name: split})


class TrainModel:
    """Draws a random number per training step; records mode switches."""

    def __init__(self):
        self.draws, self.calls = [], []

    def train(self, mode=True):
        self.calls.append('train')

    def eval(self):
        self.calls.append('eval')

    def train_step(self, batch, optim_wrapper=None):
        self.draws.append(torch.rand(1).item())
        return {}


class ValLoopDrawing:
    """A validation loop that draws from every generator."""

    def __init__(self, runner):
        self.runner, self.at = runner, []

    def run(self):
        self.at.append(self.runner.train_loop.iter)
        self.runner.model.eval()
        torch.rand(3), np.random.rand(3), random.random()


def train_runner(val_every):
    runner = SimpleNamespace(
        model=TrainModel(),
        optim_wrapper=None,
        visualizer=SimpleNamespace(dataset_meta=None),
        call_hook=lambda *args, **kwargs: None)
    loader = DataLoader([0.0, 1.0, 2.0], batch_size=1)
    if val_every is None:
        runner.val_loop = None
        runner.train_loop = EpochBasedTrainLoop(runner, loader, max_epochs=2)
    else:
        runner.val_loop = ValLoopDrawing(runner)
        runner.train_loop = StepValTrainLoop(
            runner, loader, max_epochs=2, val_every=val_every)
    torch.manual_seed(0)
    runner.train_loop.run()
    return runner


def test_step_val_train_loop_validates_every_n_steps_and_trains_alike():
    """Validations after steps 2, 4, 6 (not at epoch ends: 3 steps an
    epoch), the model back in training mode after each, and the training
    draws the same random numbers as a loop that never validates."""
    plain = train_runner(None)
    runner = train_runner(2)
    assert runner.val_loop.at == [2, 4, 6]
    assert runner.model.draws == plain.model.draws
    calls = runner.model.calls
    assert calls.count('eval') == 3
    assert all(calls[i + 1] == 'train' for i, c in enumerate(calls)
               if c == 'eval')
    with pytest.raises(ValueError, match='val_every'):
        StepValTrainLoop(runner, DataLoader([0.0]), max_epochs=1, val_every=0)
