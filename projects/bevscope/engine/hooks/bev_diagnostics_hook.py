"""How much the depth head uses the BEV, logged during training."""
import math
from typing import Dict, Iterable, List, Optional

import torch
from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper
from mmengine.optim import OptimWrapper
from torch import nn

from ...models.bev_encoders.base import eval_mode

#: Prefix of the scalars' names.
PREFIX = 'bev/'


def grad_rms(params: Iterable[nn.Parameter]) -> Optional[float]:
    """RMS gradient per element over the parameters that hold one.

    Args:
        params (Iterable[nn.Parameter]): Parameters.

    Returns:
        float or None: ``sqrt(sum g**2 / number of elements)`` over the
        parameters with a gradient; None if none has one.
    """
    total, count = 0.0, 0
    for param in params:
        if param.grad is not None:
            total += float(param.grad.detach().float().pow(2).sum())
            count += param.grad.numel()
    return math.sqrt(total / count) if count else None


class GradientProbe:
    """Read the gradient RMS of parameter groups when the optimizer steps.

    mmengine's ``OptimWrapper.update_params`` runs backward, ``step`` and
    ``zero_grad`` inside the model's ``train_step``, so ``after_train_iter``
    finds no gradient. A step pre-hook of the optimizer
    (``Optimizer.register_step_pre_hook``) reads them right before the
    update: the gradients that update applies (summed over
    ``accumulative_counts``, unscaled by AMP's GradScaler, after any
    gradient clipping, which scales all groups alike). An iteration without
    an update (accumulation, an AMP step skipped for inf) reads nothing.

    Args:
        optimizer (torch.optim.Optimizer): The optimizer to watch.
        groups (dict[str, list[nn.Parameter]]): Name -> parameters.
    """

    def __init__(self, optimizer: torch.optim.Optimizer,
                 groups: Dict[str, List[nn.Parameter]]) -> None:
        self.groups = groups
        self.readings: Dict[str, Optional[float]] = {}
        self._handle = optimizer.register_step_pre_hook(self._read)

    def _read(self, optimizer, args, kwargs) -> None:
        self.readings = {k: grad_rms(v) for k, v in self.groups.items()}

    def remove(self) -> None:
        """Stop watching."""
        self._handle.remove()


def bev_attention_shares(model: nn.Module, inputs: dict,
                         data_samples: list) -> Dict[str, float]:
    """Attention that image tokens give BEV tokens, per scale and layer.

    Runs ``model(..., mode='tensor')`` once without gradient and in eval
    mode (no dropout; BatchNorm neither uses nor updates batch statistics),
    takes the input tokens of every ScopeHead fusion layer and recomputes
    its attention with an explicit softmax (:meth:`FusionLayer.
    attention_weights`); the normal forward is untouched. Uniform attention
    would give ``num_bev / (num_img + num_bev)``.

    Args:
        model (nn.Module): A BEVScope with a BEV encoder.
        inputs (dict): Preprocessed inputs.
        data_samples (list): Their data samples.

    Returns:
        dict[str, float]: ``attn_share_s{scale}_l{layer}``: per fused scale
        (index of the encoder features) and layer, the mean over image-token
        queries, heads and samples of the summed weight on BEV tokens.
    """
    tokens = {}
    handles = []
    for scale, fusion in model.depth_head.fusions.items():
        for j, layer in enumerate(fusion.layers):
            handles.append(
                layer.register_forward_pre_hook(lambda mod, args, key=(
                    scale, j): tokens.__setitem__(key, args[0])))
    try:
        with torch.no_grad(), eval_mode(model):
            model(inputs, data_samples, mode='tensor')
            shares = {}
            for (scale, j), x in tokens.items():
                fusion = model.depth_head.fusions[scale]
                num_img = x.shape[1] - fusion.num_bev_tokens
                weights = fusion.layers[j].attention_weights(x)
                shares[f'attn_share_s{scale}_l{j}'] = float(
                    weights[:, :, :num_img, num_img:].sum(-1).mean())
    finally:
        for handle in handles:
            handle.remove()
    return shares


@HOOKS.register_module()
class BEVDiagnosticsHook(Hook):
    """Log every ``interval`` iterations how much the depth head uses the BEV.

    Two readings of one training iteration (issue 27, docs/design.md "The
    BEV must be read"), each a scalar of the message hub (``bev/...``,
    outside the ``train/`` names that the LogProcessor averages over its
    window) and of the visualizer at that iteration's step (one line of
    ``vis_data/scalars.json``, TensorBoard), also printed in one log line:

    - ``bev/attn_share_s{k}_l{j}``: per fused scale k and fusion layer j,
      the share of their attention that image tokens give BEV tokens, on
      the iteration's batch (see :func:`bev_attention_shares`);
    - ``bev/grad_rms_bev_encoder``, ``bev/grad_rms_backbone`` and their
      ratio ``bev/grad_ratio``: the RMS gradient per element of the BEV
      encoder and of the image backbone in that iteration's update (see
      :class:`GradientProbe`).

    The readings are on global iterations (``runner.iter + 1`` a multiple
    of ``interval``), whatever the epoch length. Cost: one forward without
    gradient per reading (measured in docs/model.md). A model without a
    BEV encoder (a camera-only run of a BEV config) has nothing to read: the
    hook says so once and does nothing.

    Args:
        interval (int): Iterations between readings. Defaults to 50.
    """
    priority = 'NORMAL'  # before the LoggerHook (BELOW_NORMAL)

    def __init__(self, interval: int = 50) -> None:
        if interval < 1:
            raise ValueError(f'BEVDiagnosticsHook: interval must be >= 1, '
                             f'got {interval}')
        self.interval = interval
        self._probe: Optional[GradientProbe] = None
        self._active = True

    @staticmethod
    def _model(runner) -> nn.Module:
        model = runner.model
        return model.module if is_model_wrapper(model) else model

    def before_train(self, runner) -> None:
        """Check the model and the optimizer wrapper."""
        self._active = getattr(self._model(runner), 'bev_encoder',
                               None) is not None
        if not self._active:
            runner.logger.info('BEVDiagnosticsHook: the model has no '
                               'bev_encoder; nothing to diagnose')
            return
        if not isinstance(runner.optim_wrapper, OptimWrapper):
            raise TypeError(f'BEVDiagnosticsHook reads the gradients of one '
                            f'OptimWrapper, got '
                            f'{type(runner.optim_wrapper).__name__}')

    def before_train_iter(self,
                          runner,
                          batch_idx: int,
                          data_batch: Optional[dict] = None) -> None:
        """Watch the gradients of a due iteration's update."""
        if self._active and self.every_n_train_iters(runner, self.interval):
            model = self._model(runner)
            self._probe = GradientProbe(
                runner.optim_wrapper.optimizer,
                dict(
                    bev_encoder=list(model.bev_encoder.parameters()),
                    backbone=list(model.backbone.parameters())))

    def after_train_iter(self,
                         runner,
                         batch_idx: int,
                         data_batch: Optional[dict] = None,
                         outputs: Optional[dict] = None) -> None:
        """Read the attention; log both readings of a due iteration."""
        if self._probe is None:
            return
        self._probe.remove()
        values = {
            f'grad_rms_{k}': v
            for k, v in self._probe.readings.items() if v is not None
        }
        self._probe = None
        if {'grad_rms_bev_encoder', 'grad_rms_backbone'} <= set(values) \
                and values['grad_rms_backbone'] > 0:
            values['grad_ratio'] = (
                values['grad_rms_bev_encoder'] / values['grad_rms_backbone'])
        model = self._model(runner)
        data = model.data_preprocessor(data_batch, False)
        values.update(
            bev_attention_shares(model, data['inputs'], data['data_samples']))
        values = {PREFIX + k: v for k, v in values.items()}
        for name, value in values.items():
            runner.message_hub.update_scalar(name, value)
        # 'iter' marks a training-time row (as LoggerHook's), so that the
        # curve readers do not take it for a validation
        runner.visualizer.add_scalars(
            dict(values, iter=runner.iter + 1), step=runner.iter + 1)
        runner.logger.info(
            'BEV diagnostics (iter %d): %s', runner.iter + 1,
            '  '.join(f'{k}: {v:.4g}' for k, v in values.items()))
