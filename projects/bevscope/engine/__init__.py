"""Runner parts: hooks (HOOKS), optimizer wrappers (OPTIM_WRAPPERS), the
log processor (LOG_PROCESSORS), the loops (LOOPS)."""
from .hooks import (BEVDiagnosticsHook, BEVScopeBadImageHook, PairedInitHook,
                    SurroundDepthVisHook)
from .log_processor import LossDigitsLogProcessor
from .loops import SplitsValLoop, StepValTrainLoop
from .optim_wrapper import (BEVScopeAmpOptimWrapper, CPUBF16OptimWrapper,
                            cpu_bf16_support)

__all__ = [
    'SurroundDepthVisHook', 'BEVScopeBadImageHook', 'BEVDiagnosticsHook',
    'BEVScopeAmpOptimWrapper', 'CPUBF16OptimWrapper', 'cpu_bf16_support',
    'LossDigitsLogProcessor', 'SplitsValLoop', 'PairedInitHook',
    'StepValTrainLoop'
]
