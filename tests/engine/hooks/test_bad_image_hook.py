"""The end-of-epoch count of samples skipped for bad images."""
from types import SimpleNamespace

import torch

from projects.bevscope.engine import BEVScopeBadImageHook
from projects.bevscope.utils import WorkerCounter


class Logger:

    def __init__(self):
        self.lines = []

    def warning(self, line):
        self.lines.append(('warning', line))

    def info(self, line):
        self.lines.append(('info', line))


def dataset(mode: str, count: int = 0):
    counter = WorkerCounter()
    counter.add(count)
    return SimpleNamespace(on_bad_image=mode, bad_image_counter=counter)


def runner(train_dataset, epoch=0):
    return SimpleNamespace(
        train_dataloader=SimpleNamespace(dataset=train_dataset),
        epoch=epoch,
        logger=Logger())


def test_logs_the_epoch_count_and_restarts_it():
    skipping = dataset('skip', 3)
    run = runner(skipping, epoch=4)
    BEVScopeBadImageHook().after_train_epoch(run)
    assert run.logger.lines == [
        ('warning',
         'epoch 5: 3 sample(s) skipped for bad images (on_bad_image="skip")')
    ]
    assert skipping.bad_image_counter.total() == 0
    BEVScopeBadImageHook().after_train_epoch(run)
    assert run.logger.lines[-1] == (
        'info',
        'epoch 5: 0 sample(s) skipped for bad images (on_bad_image="skip")')


def test_sums_wrapped_datasets_and_ignores_failing_ones():
    wrapper = SimpleNamespace(datasets=[
        dataset('skip', 2),
        SimpleNamespace(dataset=dataset('skip', 5))
    ])
    run = runner(wrapper)
    BEVScopeBadImageHook().after_train_epoch(run)
    assert run.logger.lines == [
        ('warning',
         'epoch 1: 7 sample(s) skipped for bad images (on_bad_image="skip")')
    ]
    run = runner(dataset('fail', 0))
    BEVScopeBadImageHook().after_train_epoch(run)
    assert run.logger.lines == []


def test_counter_slots_of_workers_add_up(monkeypatch):
    counter = WorkerCounter(slots=4)
    counter.add()  # the main process
    for worker in range(5):  # worker 3 shares a slot with worker 0
        info = SimpleNamespace(id=worker)
        monkeypatch.setattr(torch.utils.data, 'get_worker_info', lambda: info)
        counter.add(2)
    assert counter.counts.is_shared()
    assert counter.total() == 11 and counter.pop() == 11
    assert counter.total() == 0
