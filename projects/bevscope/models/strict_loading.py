"""A checkpoint of another architecture is an error, not a warning.

mmengine loads checkpoints non-strictly and only warns; a BEVScope
checkpoint with other sizes, or one without the BEV encoder, would then
silently leave parts of the model random.
"""
from typing import Mapping

from torch import Tensor


def check_architecture(own: Mapping[str, Tensor],
                       state_dict: Mapping[str, Tensor], prefix: str) -> None:
    """Raise unless a checkpoint has exactly the model's tensors.

    Args:
        own (Mapping[str, Tensor]): The model's ``state_dict()`` (keys
            without ``prefix``).
        state_dict (Mapping[str, Tensor]): The checkpoint's, as
            ``_load_from_state_dict`` receives it.
        prefix (str): The model's prefix in ``state_dict``.

    Raises:
        RuntimeError: Counting the missing, unexpected and mis-shaped keys
            and naming the modules they belong to.
    """
    own = {prefix + k: v for k, v in own.items()}
    given = {k for k in state_dict if k.startswith(prefix)}
    missing = sorted(set(own) - given)
    unexpected = sorted(given - set(own))
    shapes = [
        f'{k}: checkpoint {tuple(state_dict[k].shape)} vs model '
        f'{tuple(v.shape)}' for k, v in own.items()
        if k in state_dict and state_dict[k].shape != v.shape
    ]
    if missing or unexpected or shapes:

        def modules(keys):
            return sorted({k[len(prefix):].split('.')[0] for k in keys})

        raise RuntimeError(
            'BEVScope: the checkpoint is from another architecture: '
            f'{len(missing)} missing keys (in {modules(missing)}, e.g. '
            f'{missing[:3]}), {len(unexpected)} unexpected keys (in '
            f'{modules(unexpected)}, e.g. {unexpected[:3]}), '
            f'{len(shapes)} shape mismatches {shapes[:3]}')
