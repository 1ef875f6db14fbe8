"""Initial weights that depend on a module's name, not on its neighbours.

PyTorch draws a layer's initial weights from the global generator when the
layer is built, so a module's weights depend on everything built before it:
BEVScope builds the backbone, the neck and BEV encoder (if any), the depth
head, then the pose net, and the pose net of a camera-only variant starts
from other weights than the BEVFormer variant's with the same seed. A
paired comparison of two variants (one seed each, the difference taken
per seed) then compares two initialisations as well as two designs.
``init_by_name`` draws every module's weights from a generator seeded by
(seed, the module's name), so that two variants with the same seed start
the modules they share (same name, same shapes) from the same weights.
"""
import hashlib
from contextlib import contextmanager
from typing import Callable, Iterator, Optional

import torch
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper
from mmengine.registry import HOOKS
from torch import nn


def name_seed(seed: int, name: str) -> int:
    """A 63-bit seed of (seed, module name), the same on every machine."""
    digest = hashlib.sha256(f'{seed}/{name}'.encode()).digest()
    return int.from_bytes(digest[:8], 'little') >> 1


def _reset(module: nn.Module) -> Optional[Callable[[], None]]:
    """The module's own PyTorch initialiser, if it has one."""
    for attr in ('reset_parameters', '_reset_parameters'):
        method = getattr(module, attr, None)
        if callable(method):
            return method
    return None


@contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """Seed torch's generators (CPU and CUDA); restore them on exit."""
    with torch.random.fork_rng(devices=range(torch.cuda.device_count())):
        torch.manual_seed(seed)
        yield


def init_by_name(model: nn.Module, seed: int) -> None:
    """Initialise ``model`` as when built, each module from its own seed.

    First every module's ``reset_parameters`` (``_reset_parameters`` for
    ``nn.MultiheadAttention``), children before their parent as at
    construction, each under a generator seeded by :func:`name_seed` of
    the module's qualified name; then each top-level child's mmengine
    ``init_weights`` (its ``init_cfg``: Kaiming for a ResNet, a released
    checkpoint, ...) under the seed of the child's name, which marks it
    initialised, so the Runner's ``init_weights`` that follows leaves it
    as it is and applies only what the model itself adds. Parameters that
    a module draws in its own ``__init__`` without a ``reset_parameters``
    keep their values as built.

    Args:
        model (nn.Module): The model (a model wrapper is unwrapped).
        seed (int): The run's seed.
    """
    if is_model_wrapper(model):
        model = model.module

    def visit(module: nn.Module, name: str) -> None:
        for child_name, child in module.named_children():
            visit(child, f'{name}.{child_name}' if name else child_name)
        reset = _reset(module)
        if reset is not None:
            with _seeded(name_seed(seed, name)):
                reset()

    visit(model, '')
    for name, child in model.named_children():
        init = getattr(child, 'init_weights', None)
        if callable(init) and not getattr(child, 'is_init', False):
            with _seeded(name_seed(seed, name)):
                init()


@HOOKS.register_module()
class PairedInitHook(Hook):
    """Initialise the model with :func:`init_by_name` before training.

    Runs at the first ``before_run`` (``runner.train()``'s), before the
    Runner's own ``init_weights`` (which then skips the modules initialised
    here) and before a checkpoint is loaded or resumed (which replaces
    them); never again: ``runner.test()`` calls ``before_run`` too, after
    the weights are trained or loaded. A study (``tools/study.py``,
    :func:`projects.bevscope.studies.run_config`) adds it to every run, so
    that one seed gives every variant of a study the same initial weights
    of the modules they share (on one kind of device: a model the Runner
    has moved to a GPU draws on the GPU's generator).
    Every generator is as before afterwards.

    Args:
        seed (int, optional): Defaults to None (the Runner's seed,
            ``randomness.seed``).
    """

    priority = 'VERY_HIGH'

    def __init__(self, seed: Optional[int] = None) -> None:
        self.seed = seed
        self.done = False

    def before_run(self, runner) -> None:
        """Draw the initial weights, the first time only."""
        if self.done:
            return
        self.done = True
        init_by_name(runner.model,
                     runner.seed if self.seed is None else self.seed)
