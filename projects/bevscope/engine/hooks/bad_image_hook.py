"""End-of-epoch count of the training samples skipped for bad images."""
from typing import Any, Iterator

import torch
from mmdet3d.registry import HOOKS
from mmengine.dist import all_reduce
from mmengine.hooks import Hook


def _datasets(dataset: Any) -> Iterator[Any]:
    """A dataset and those it wraps (``dataset`` / ``datasets``)."""
    yield dataset
    inner = getattr(dataset, 'dataset', None)
    if inner is not None:
        yield from _datasets(inner)
    for child in getattr(dataset, 'datasets', None) or []:
        yield from _datasets(child)


@HOOKS.register_module()
class BEVScopeBadImageHook(Hook):
    """Log how many samples ``on_bad_image='skip'`` left out in an epoch.

    ``SurroundDepthDataset(on_bad_image='skip')`` warns once per skipped
    sample, in whichever DataLoader worker met the file; this hook adds the
    counts of all workers and ranks (``bad_image_counter``) at the end of
    every training epoch and logs one line (a warning; information when it
    is 0). It does nothing for datasets that fail on bad images.
    """

    priority = 'LOW'

    def after_train_epoch(self, runner) -> None:
        """Log and reset the epoch's count."""
        counters = [
            d.bad_image_counter
            for d in _datasets(runner.train_dataloader.dataset)
            if getattr(d, 'on_bad_image', None) == 'skip'
        ]
        if not counters:
            return
        count = torch.tensor(sum(c.pop() for c in counters))
        all_reduce(count)
        log = runner.logger.warning if count > 0 else runner.logger.info
        log(f'epoch {runner.epoch + 1}: {int(count)} sample(s) skipped for '
            f'bad images (on_bad_image="skip")')


__all__ = ['BEVScopeBadImageHook']
