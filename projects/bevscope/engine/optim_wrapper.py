"""Mixed-precision optimizer wrapper that tolerates a skipped update."""
import torch
from mmdet3d.registry import OPTIM_WRAPPERS
from mmengine.optim import AmpOptimWrapper


def has_gradient(optimizer: torch.optim.Optimizer) -> bool:
    """Whether any parameter of ``optimizer`` holds a gradient."""
    return any(p.grad is not None for group in optimizer.param_groups
               for p in group['params'])


@OPTIM_WRAPPERS.register_module()
class BEVScopeAmpOptimWrapper(AmpOptimWrapper):
    """mmengine's ``AmpOptimWrapper`` that skips a step without gradients.

    ``BEVScope`` answers a non-finite loss with zero losses that are not
    connected to any parameter (the update is skipped, see
    ``BEVScope._guard_finite``). Plain ``OptimWrapper`` then steps over
    parameters without gradient, which changes nothing; but
    ``torch.cuda.amp.GradScaler`` asserts ("No inf checks were recorded for
    this optimizer") when no gradient was unscaled. This wrapper leaves out
    the scaler's step and update when no parameter has a gradient: the
    parameters, the optimizer state and the loss scale stay as they were.
    Otherwise it is ``AmpOptimWrapper`` (``tools/train.py --amp`` selects
    it; arguments as ``AmpOptimWrapper``).
    """

    def step(self, **kwargs) -> None:
        """Update the parameters, unless none has a gradient.

        Args:
            kwargs: Passed to :meth:`torch.optim.Optimizer.step`.
        """
        if not has_gradient(self.optimizer):
            return
        super().step(**kwargs)


__all__ = ['BEVScopeAmpOptimWrapper', 'has_gradient']
