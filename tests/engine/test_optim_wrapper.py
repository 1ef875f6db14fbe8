"""A non-finite loss skips the update with mixed precision (AMP) too.

BEVScope's ``guard_finite`` answers a non-finite loss with zero losses that
reach no parameter. ``torch.cuda.amp.GradScaler`` asserts on such a step;
``BEVScopeAmpOptimWrapper`` leaves the step out. On a CPU-only machine the
scaler's bookkeeping runs on CPU tensors (torch 2.1 has no CPU kernels for
unscaling); its ``step`` with the assertion is torch's own.
"""
import copy
from collections import defaultdict

import pytest
import torch
from mmengine.optim import AmpOptimWrapper
from mmengine.optim.optimizer import amp_optimizer_wrapper
from torch import nn
from torch.cuda.amp import GradScaler, grad_scaler

from projects.bevscope.engine import BEVScopeAmpOptimWrapper
from projects.bevscope.models.losses.utils import guard_finite

DEVICES = ['cpu'] + (['cuda'] if torch.cuda.is_available() else [])
pytestmark = pytest.mark.filterwarnings(
    'ignore:torch.cuda.amp.GradScaler is enabled, but CUDA is not available')


class CPUGradScaler(GradScaler):
    """GradScaler whose unscale and update run on CPU tensors."""

    def __init__(self, init_scale: float = 2.0**16) -> None:
        available = grad_scaler.amp_definitely_not_available
        grad_scaler.amp_definitely_not_available = lambda: False
        try:  # torch disables the scaler without CUDA
            super().__init__(init_scale=init_scale)
        finally:
            grad_scaler.amp_definitely_not_available = available

    def scale(self, outputs):
        if self._scale is None:
            self._lazy_init_scale_growth_tracker(outputs.device)
        return outputs * self._scale

    def _unscale_grads_(self, optimizer, inv_scale, found_inf, allow_fp16):
        for group in optimizer.param_groups:
            for param in group['params']:
                if param.grad is not None:
                    found_inf += (~torch.isfinite(param.grad)).any()
                    param.grad.mul_(inv_scale)
        return {
            found_inf.device: found_inf
        } if any(p.grad is not None for g in optimizer.param_groups
                 for p in g['params']) else {}

    def update(self, new_scale=None):
        found = [
            v for state in self._per_optimizer_states.values()
            for v in state['found_inf_per_device'].values()
        ]
        assert found, 'No inf checks were recorded prior to update.'
        if sum(found) > 0:
            self._scale *= self._backoff_factor
        self._per_optimizer_states = defaultdict(
            grad_scaler._refresh_per_optimizer_state)


def make_wrapper(cls, model: nn.Module, device: str, monkeypatch, **kwargs):
    monkeypatch.setattr(amp_optimizer_wrapper, 'is_cuda_available',
                        lambda: True)
    wrapper = cls(
        optimizer=torch.optim.Adam(model.parameters(), lr=0.1), **kwargs)
    if device == 'cpu':
        wrapper.loss_scaler = CPUGradScaler()
    return wrapper


def guarded_loss(model: nn.Module, x: torch.Tensor, nan: bool):
    """The model's loss after BEVScope's finite guard (as in training)."""
    out = model(x).mean()
    losses = dict(loss_a=out * (float('nan') if nan else 1.0), loss_b=out)
    guarded = guard_finite(losses)
    return sum(guarded.values())


@pytest.mark.parametrize('device', DEVICES)
@pytest.mark.parametrize('clip_grad', [None, dict(max_norm=1.0)])
def test_mmengine_amp_wrapper_asserts_on_a_skipped_loss(
        device, clip_grad, monkeypatch):
    """The failure the wrapper exists for."""
    model = nn.Linear(4, 2).to(device)
    wrapper = make_wrapper(
        AmpOptimWrapper, model, device, monkeypatch, clip_grad=clip_grad)
    loss = guarded_loss(model, torch.ones(3, 4, device=device), nan=True)
    with pytest.raises(AssertionError, match='No inf checks were recorded'):
        wrapper.update_params(loss)


@pytest.mark.parametrize('device', DEVICES)
@pytest.mark.parametrize('clip_grad', [None, dict(max_norm=1.0)])
def test_non_finite_loss_skips_the_amp_step(device, clip_grad, monkeypatch):
    model = nn.Linear(4, 2).to(device)
    wrapper = make_wrapper(
        BEVScopeAmpOptimWrapper,
        model,
        device,
        monkeypatch,
        clip_grad=clip_grad)
    x = torch.ones(3, 4, device=device)
    before = copy.deepcopy(model.state_dict())
    wrapper.update_params(guarded_loss(model, x, nan=True))
    for key, value in model.state_dict().items():
        assert torch.equal(value, before[key]), key
    assert not wrapper.optimizer.state  # Adam took no step at all
    assert all(p.grad is None for p in model.parameters())
    scale = wrapper.loss_scaler.get_scale()
    # the next, finite loss trains normally through the scaler
    wrapper.update_params(guarded_loss(model, x, nan=False))
    moved = max((value - before[key]).abs().max().item()
                for key, value in model.state_dict().items())
    assert moved > 0.05  # Adam's first step moves by ~lr = 0.1
    assert len(wrapper.optimizer.state) == 2
    assert wrapper.loss_scaler.get_scale() >= scale
