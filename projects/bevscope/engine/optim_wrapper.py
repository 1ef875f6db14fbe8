"""Mixed-precision optimizer wrappers: CUDA (float16 with a loss scaler,
tolerating a skipped update) and CPU (bfloat16 autocast where the CPU has
native bf16 instructions)."""
import logging
import platform
from contextlib import contextmanager
from typing import Optional, Tuple

import torch
from mmdet3d.registry import OPTIM_WRAPPERS
from mmengine.logging import print_log
from mmengine.optim import AmpOptimWrapper, OptimWrapper
from torch import nn

# /proc/cpuinfo flags of native bf16 arithmetic: AVX512-BF16 (AMD Zen 4,
# Intel Cooper Lake / Sapphire Rapids) and AMX-BF16 (Sapphire Rapids).
# Without them oneDNN emulates bf16 with float32 instructions plus
# conversions, which is slower than float32.
NATIVE_BF16_FLAGS = ('avx512_bf16', 'amx_bf16')


def has_gradient(optimizer: torch.optim.Optimizer) -> bool:
    """Whether any parameter of ``optimizer`` holds a gradient."""
    return any(p.grad is not None for group in optimizer.param_groups
               for p in group['params'])


@OPTIM_WRAPPERS.register_module()
class BEVScopeAmpOptimWrapper(AmpOptimWrapper):
    """mmengine's ``AmpOptimWrapper`` that skips a step without gradients.

    ``BEVScope`` answers a non-finite loss with zero losses that are not
    connected to any parameter (the update is skipped, see
    ``models.losses.utils.guard_finite``). Plain ``OptimWrapper`` then steps
    over parameters without gradient, which changes nothing; but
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


def cpu_bf16_support(cpuinfo: Optional[str] = None) -> Tuple[bool, str]:
    """Whether this CPU computes bf16 natively, and why (one line).

    Args:
        cpuinfo (str, optional): Text of ``/proc/cpuinfo``; read from the
            system (Linux x86) when None.

    Returns:
        tuple[bool, str]: ``(native, reason)``; ``reason`` names the flag
        found, or what is missing.
    """
    if cpuinfo is None:
        if platform.system() != 'Linux' or platform.machine() not in ('x86_64',
                                                                      'AMD64'):
            return False, (f'bf16 support not detected on '
                           f'{platform.system()} {platform.machine()} '
                           '(only x86 Linux is checked)')
        try:
            with open('/proc/cpuinfo') as f:
                cpuinfo = f.read()
        except OSError as err:
            return False, f'/proc/cpuinfo not readable ({err})'
    flags = set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(':')
        if key.strip() == 'flags':
            flags.update(value.split())
            break
    found = [f for f in NATIVE_BF16_FLAGS if f in flags]
    if found:
        return True, f'native bf16 ({", ".join(found)})'
    return False, (f'no native bf16 on this CPU (none of '
                   f'{", ".join(NATIVE_BF16_FLAGS)} in /proc/cpuinfo): '
                   'bf16 would be emulated and slower')


@OPTIM_WRAPPERS.register_module()
class CPUBF16OptimWrapper(OptimWrapper):
    """bfloat16 autocast of the forward pass on the CPU (``--amp`` there).

    mmengine's ``AmpOptimWrapper`` is CUDA/NPU/MLU only (it asserts). On
    the CPU no loss scaler is needed: bfloat16 has float32's exponent
    range, so gradients do not underflow; parameters, gradients and the
    optimizer state stay float32. Inside :meth:`optim_context` the
    networks' convolutions and matrix products run in bf16 (PyTorch's
    CPU autocast lists); ``BEVScope`` casts the networks' outputs back and
    computes warps, photometric errors, the automask minimum, the adaptive
    weight and the other losses in float32 with autocast off
    (``BEVScope.loss``, ``geometry.no_autocast``). Arguments as
    ``OptimWrapper``.

    Built on a CPU without native bf16 (a study or config naming this
    wrapper directly, where ``--amp`` would have stayed in float32), it
    warns in one line: emulated bf16 gives the same kind of numbers, many
    times slower (a BEVFormer synthetic step ran ~7x slower than float32
    on an AVX2-only AMD EPYC).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        native, reason = cpu_bf16_support()
        if not native:
            print_log(
                f'CPUBF16OptimWrapper: {reason}; it trains in bf16 anyway '
                '(use tools/train.py --amp to fall back to float32)',
                logger='current',
                level=logging.WARNING)

    @contextmanager
    def optim_context(self, model: nn.Module):
        """The parent's context (gradient accumulation) under bf16
        autocast.

        Args:
            model (nn.Module): The trained model.
        """
        with super().optim_context(model), torch.autocast(
                device_type='cpu', dtype=torch.bfloat16):
            yield


__all__ = [
    'BEVScopeAmpOptimWrapper', 'CPUBF16OptimWrapper', 'cpu_bf16_support',
    'has_gradient'
]
