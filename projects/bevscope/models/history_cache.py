"""The test-time cache of the temporal BEV's history state.

In evaluation, in scene order, the state an encoder that ``uses_history``
returns for one keyframe is the history of the next one (BEVFormer's
``prev_frame_info``). :class:`HistoryCache` keeps the last batch's states,
keyed by ``(scene_token, frame_idx)``; a sample whose predecessor in its
scene (same ``scene_token``, ``frame_idx - 1``) was in the last batch
reuses that state instead of running backbone and encoder on its history
images. At a scene start, after a gap or out of order the state is
computed. Only the previous keyframe as history can hit (an adjacent sweep
is not a keyframe of the sequence). docs/encoders.md "Test-time cache".

With BEVFormer the reused state is the BEV that itself saw its history
(recursive, as BEVFormer's test), the computed one saw none (as in
training); with BEVDet4D the two are the same pooled map, placed at camera
0's ego pose of the history frame (computed) or at the LiDAR's of that
keyframe (cached): the same grid where the two share an ego pose.
"""
from collections.abc import Mapping
from typing import Callable, Dict, Iterator, List, Optional, Tuple

import torch
from mmdet3d.structures.det3d_data_sample import SampleList
from torch import Tensor

from .frame_layout import history_name
from .geometry import inverse

#: ``(scene_token, frame_idx)`` of a sample.
Key = Tuple[str, int]


class HistoryCache(Mapping):
    """The history states of the last batch, for the next one.

    A read-only mapping ``(scene_token, frame_idx) -> dict(state=(C_s, Hb,
    Wb), lidar2global=(4, 4))`` of the samples last stored; the states are
    detached. It is not a module: nothing of it reaches a checkpoint.
    """

    def __init__(self) -> None:
        self._states: Dict[Key, Dict[str, Tensor]] = {}

    def __getitem__(self, key: Key) -> Dict[str, Tensor]:
        return self._states[key]

    def __iter__(self) -> Iterator[Key]:
        return iter(self._states)

    def __len__(self) -> int:
        return len(self._states)

    @staticmethod
    def keys_of(data_samples: Optional[SampleList]) -> Optional[List[Key]]:
        """The cache keys of a batch that can use the cache.

        Args:
            data_samples (list[Det3DDataSample], optional): The batch.

        Returns:
            list[Key] or None: ``(scene_token, frame_idx)`` of each sample
            when the history is the previous keyframe and every sample
            knows both; else None.
        """
        if not data_samples or history_name(data_samples) != 'prev_keyframe':
            return None
        metas = [ds.metainfo for ds in data_samples]
        if not all('scene_token' in m and 'frame_idx' in m for m in metas):
            return None
        return [(m['scene_token'], int(m['frame_idx'])) for m in metas]

    def clear(self) -> None:
        """Forget every state."""
        self._states = {}

    def store(self, keys: List[Key], state: Tensor,
              lidar2global: Tensor) -> None:
        """Keep this batch's states in place of the last batch's.

        Args:
            keys (list[Key]): One per sample.
            state (Tensor): (B, C_s, Hb, Wb) the encoder's output state.
            lidar2global (Tensor): (B, 4, 4) the keyframe LiDAR frame of
                each sample.
        """
        self._states = {}
        for b, key in enumerate(keys):
            self._states[key] = dict(
                state=state[b].detach(), lidar2global=lidar2global[b])

    def gather(
            self, inputs: dict, keys: Optional[List[Key]],
            compute: Callable[[dict], Dict[str, Tensor]]) -> Dict[str, Tensor]:
        """Each sample's history state: its predecessor's, or computed.

        Args:
            inputs (dict): Preprocessed inputs, batch B (``lidar2ego`` and
                ``lidar_ego2global`` (B, 4, 4) give the current LiDAR
                frame).
            keys (list[Key], optional): :meth:`keys_of` the batch; None
                computes every state.
            compute (callable): Takes inputs of the samples that miss (all
                of ``inputs`` where all miss, else its tensors indexed by
                them) and returns ``state`` (B', C_s, Hb, Wb) and
                ``lidar2global`` (B', 4, 4), the history's LiDAR frame.

        Returns:
            dict[str, Tensor]: ``history`` (B, C_s, Hb, Wb) and
            ``curr2prev`` (B, 4, 4), current LiDAR frame -> the history's.
        """
        batch = inputs['imgs'].shape[0]
        hits = [None] * batch
        if keys is not None:
            hits = [self._states.get((scene, idx - 1)) for scene, idx in keys]
        miss = [b for b, hit in enumerate(hits) if hit is None]
        states, prev2global = [None] * batch, [None] * batch
        if miss:
            sub = inputs if len(miss) == batch else {
                k: v[miss]
                for k, v in inputs.items() if isinstance(v, Tensor)
            }
            out = compute(sub)
            for j, b in enumerate(miss):
                states[b] = out['state'][j]
                prev2global[b] = out['lidar2global'][j]
        for b, hit in enumerate(hits):
            if hit is not None:
                states[b], prev2global[b] = hit['state'], hit['lidar2global']
        curr2global = inputs['lidar_ego2global'] @ inputs['lidar2ego']
        return dict(
            history=torch.stack(states),
            curr2prev=inverse(torch.stack(prev2global)) @ curr2global)
