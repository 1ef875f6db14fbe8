"""Small helpers shared by the BEVScope losses."""
from typing import Optional

import torch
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
