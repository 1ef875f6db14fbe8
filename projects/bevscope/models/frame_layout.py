"""The frames of a batch on its T axis, and the checks of a batch.

``SurroundDepthDataPreprocessor`` stacks every loaded frame of a camera on
the T axis of ``imgs``, ``imgs_raw``, ``cam2img``, ``cam2ego`` and
``ego2global`` (B, N, T, ...), named by the samples' ``frame_ids``: the
photometric frames first (the target 0, then e.g. -1, 1), the history
frame of the temporal BEV named by a string (``'prev_keyframe'``), and
last a partner sample's frames for ``swap_bev`` (``'swap'``,
``'swap_<history>'``; docs/encoders.md "Fair ablations").
"""
from typing import List, Optional, Sequence, Tuple

from mmdet3d.structures.det3d_data_sample import SampleList

from ..datasets import is_swap_frame

#: Inputs with a T axis (B, N, T, ...), one entry per ``frame_ids`` entry.
FRAME_KEYS = ('imgs', 'imgs_raw', 'cam2img', 'cam2ego', 'ego2global')


def history_name(data_samples: Optional[SampleList]) -> Optional[str]:
    """The history frame named at the end of ``frame_ids``, or None.

    Args:
        data_samples (list[Det3DDataSample], optional): A batch's samples
            (the first one's ``frame_ids``; a partner's swap frames are
            skipped).

    Returns:
        str or None: E.g. ``'prev_keyframe'``.
    """
    if not data_samples:
        return None
    ids = [
        f for f in data_samples[0].metainfo.get('frame_ids', [0])
        if not is_swap_frame(f)
    ]
    return ids[-1] if ids and isinstance(ids[-1], str) else None


def check_frame_ids(inputs: dict, data_samples: Optional[SampleList],
                    cam_names: Sequence[str]) -> List[int]:
    """Check a batch against the model's cameras; return its frame ids.

    Args:
        inputs (dict): Preprocessed inputs, ``imgs`` (B, N, T, 3, H, W).
        data_samples (list[Det3DDataSample], optional): With ``frame_ids``
            and ``cam_names`` in their metainfo; without them T must be 1.
        cam_names (Sequence[str]): The cameras the model is built for.

    Returns:
        list[int]: The photometric frames' ids (target first); a
        history frame named at the end of ``frame_ids`` is left out
        (it is the last index of T), and so are a partner's frames.

    Raises:
        ValueError: Naming what does not match.
    """
    cam_names = list(cam_names)
    imgs = inputs.get('imgs')
    if imgs is None or imgs.dim() != 6:
        shape = None if imgs is None else tuple(imgs.shape)
        raise ValueError(f"BEVScope: inputs['imgs'] must be "
                         f'(B, N, T, 3, H, W), got {shape}')
    n, t, _, h, w = imgs.shape[1:]
    if n != len(cam_names):
        raise ValueError(f'BEVScope: the batch has {n} cameras, the '
                         f'model is configured for {len(cam_names)} '
                         f'(cam_names={cam_names})')
    if h % 32 or w % 32:
        raise ValueError(f'BEVScope: image size {(h, w)} must be '
                         'divisible by 32')
    if not data_samples:
        if t != 1:
            raise ValueError('BEVScope: a batch of several frames needs '
                             'data_samples with frame_ids')
        return [0]
    metas = [ds.metainfo for ds in data_samples]
    for meta in metas:
        names = list(meta.get('cam_names', cam_names))
        if names != cam_names:
            raise ValueError(f'BEVScope: sample {meta.get("token")} has '
                             f'cameras {names}, the model is configured '
                             f'for {cam_names}')
        given = list(meta.get('frame_ids', [0]))
        if given != list(metas[0].get('frame_ids', [0])):
            raise ValueError('BEVScope: samples of one batch have '
                             'different frame_ids')
    history = history_name(data_samples)
    own = [f for f in given if not is_swap_frame(f)]
    ids = [int(f) for f in own[:len(own) - (history is not None)]]
    if (len(given) != t or not ids or ids[0] != 0 or own != given[:len(own)]):
        raise ValueError(f'BEVScope: frame_ids {given} must start with '
                         f'the target 0 and match the {t} frames of '
                         f'imgs (a history frame last, then a '
                         f"partner's frames)")
    return ids


def split_partner(inputs: dict,
                  data_samples: Optional[SampleList],
                  required: bool = False) -> Tuple[dict, Optional[dict]]:
    """Take a partner sample's frames off the inputs.

    Args:
        inputs (dict): Preprocessed inputs, a partner's frames (if any)
            last on the T axis.
        data_samples (list[Det3DDataSample], optional): Name the frames.
        required (bool): Raise where the batch has no partner frames (the
            model's ``swap_bev``). Defaults to False.

    Returns:
        tuple[dict, dict | None]: The inputs without the partner's
        frames, and the partner's inputs (its frames on T, target
        first; its ``lidar2img``, ``lidar2ego``, ``lidar_ego2global``),
        or None where the batch has none.
    """
    ids = list(data_samples[0].metainfo.get('frame_ids', [0])) \
        if data_samples else [0]
    first = next((t for t, f in enumerate(ids) if is_swap_frame(f)), None)
    if first is None:
        if required:
            raise ValueError(
                "BEVScope: swap_bev=True needs each sample's partner "
                'frames; set bev_swap_seed in the test dataset (configs/'
                'bevscope_bevformer_synthetic_swap-bev.py)')
        return inputs, None
    own, partner = {}, {}
    for key, value in inputs.items():
        if key.startswith('swap_'):
            partner[key[len('swap_'):]] = value
        elif key in FRAME_KEYS:
            own[key] = value[:, :, :first]
            partner[key] = value[:, :, first:]
        else:
            own[key] = value
    return own, partner
