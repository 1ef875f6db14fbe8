"""Small helpers shared by the BEVScope losses."""
import logging
from typing import Dict, Optional

import torch
from mmengine.dist import all_reduce
from mmengine.logging import print_log
from torch import Tensor


def masked_mean(values: Tensor, mask: Optional[Tensor] = None) -> Tensor:
    """Mean of ``values`` where ``mask`` is True; 0 for an empty mask.

    Masked-out entries get exactly zero gradient, also where they are inf,
    and an empty mask yields a zero loss with a zero (not NaN) gradient.

    Args:
        values (Tensor): Any shape.
        mask (Tensor, optional): Bool, broadcastable to ``values``.
            Defaults to None (plain mean).

    Returns:
        Tensor: Scalar.
    """
    if mask is None:
        return values.mean()
    mask = mask.expand_as(values)
    kept = torch.where(mask, values, torch.zeros_like(values))
    return kept.sum() / mask.sum().clamp(min=1).to(values.dtype)


def guard_finite(losses: Dict[str, Tensor]) -> Dict[str, Tensor]:
    """Replace all losses by zero leaves if any term is not finite.

    The zero leaves require grad but reach no parameter, so backward writes
    no gradient and an optimizer, which skips parameters without one,
    leaves weights and moments untouched. Under DDP the decision is
    all-reduced, so every rank skips together; a warning names the terms.

    Args:
        losses (dict[str, Tensor]): The ``loss_*`` terms of a batch.

    Returns:
        dict[str, Tensor]: ``losses`` itself where all are finite, else the
        same keys with zero leaf tensors.
    """
    bad = [k for k, v in losses.items() if not torch.isfinite(v).all()]
    flag = next(iter(losses.values())).new_tensor(float(len(bad)))
    all_reduce(flag)
    if flag.item() == 0:
        return losses
    print_log(
        f'BEVScope: non-finite loss term(s) '
        f'{bad or "on another rank"}; this update is skipped',
        logger='current',
        level=logging.WARNING)
    return {
        k: torch.zeros((), device=v.device, requires_grad=True)
        for k, v in losses.items()
    }
