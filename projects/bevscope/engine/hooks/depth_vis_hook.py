"""Depth mosaics of fixed validation samples, sent to the visualizer."""
from typing import List, Optional, Sequence

import numpy as np
from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from ...visualization import surround_mosaic


def images_of(data_batch: dict, index: int) -> np.ndarray:
    """The target-frame images of one sample of a batch.

    Args:
        data_batch (dict): The dataloader's batch; ``inputs['imgs']`` is a
            list of B uint8 tensors (N, T, 3, H, W) or one (B, N, T, 3, H,
            W) tensor.
        index (int): Sample index in the batch.

    Returns:
        np.ndarray: (N, H, W, 3) uint8 RGB of frame 0.
    """
    imgs = data_batch['inputs']['imgs'][index]
    return imgs[:, 0].permute(0, 2, 3, 1).cpu().numpy().astype(np.uint8)


@HOOKS.register_module()
class SurroundDepthVisHook(Hook):
    """Send depth mosaics of a few fixed val samples at each validation.

    At every validation the mosaic of :func:`surround_mosaic` (the cameras
    in the nuScenes layout above their predicted depth, colour bar in
    metres) of each chosen sample goes to ``runner.visualizer.add_image``
    under the name ``depth_<token>`` with the training iteration as step,
    i.e. to every configured visualizer backend: with mmengine's
    ``LocalVisBackend`` to ``<work_dir>/<timestamp>/vis_data/vis_image/
    depth_<token>_<iter>.png``, with ``TensorboardVisBackend`` to the
    TensorBoard image tab (one slider over the training).

    The samples are fixed for the whole run: ``sample_tokens`` if given,
    else ``num_samples`` evenly spaced over the val dataset. The mosaics
    are drawn on the rank that evaluates the sample; mmengine's visualizer
    writes only on rank 0, so in distributed validation only rank 0's share
    of the chosen samples is sent.

    Args:
        num_samples (int): How many evenly spaced val samples to show when
            ``sample_tokens`` is None. Defaults to 3.
        sample_tokens (Sequence[str], optional): Sample tokens to show.
            Defaults to None.
        depth_range (Sequence[float]): ``(near, far)`` metres of the colour
            map (fixed, so that colours compare across iterations). Defaults
            to (5.0, 80.0).
        cmap (str): Matplotlib colour map. Defaults to 'magma'.
    """

    priority = 'LOW'

    def __init__(self,
                 num_samples: int = 3,
                 sample_tokens: Optional[Sequence[str]] = None,
                 depth_range: Sequence[float] = (5.0, 80.0),
                 cmap: str = 'magma') -> None:
        if sample_tokens is None and num_samples < 1:
            raise ValueError(f'SurroundDepthVisHook: num_samples must be >= '
                             f'1, got {num_samples}')
        self.num_samples = num_samples
        self.sample_tokens = None if sample_tokens is None else list(
            sample_tokens)
        self.depth_range = tuple(float(d) for d in depth_range)
        self.cmap = cmap
        self._tokens: List[str] = []

    def before_val(self, runner) -> None:
        """Choose the samples (once) and check the tokens exist."""
        if self._tokens:
            return
        dataset = runner.val_loop.dataloader.dataset
        tokens = [
            dataset.get_data_info(i)['token'] for i in range(len(dataset))
        ]
        if self.sample_tokens is not None:
            missing = [t for t in self.sample_tokens if t not in tokens]
            if missing:
                raise ValueError(f'SurroundDepthVisHook: sample token(s) '
                                 f'{missing} not in the val dataset '
                                 f'({len(tokens)} samples)')
            self._tokens = list(self.sample_tokens)
        else:
            count = min(self.num_samples, len(tokens))
            picks = np.linspace(0, len(tokens) - 1, count).round()
            self._tokens = [tokens[int(i)] for i in picks]

    def after_val_iter(self,
                       runner,
                       batch_idx: int,
                       data_batch: Optional[dict] = None,
                       outputs: Optional[Sequence] = None) -> None:
        """Draw and send the mosaics of the chosen samples in this batch."""
        for k, sample in enumerate(outputs or []):
            token = sample.metainfo.get('token')
            if token not in self._tokens:
                continue
            mosaic = surround_mosaic(
                images_of(data_batch, k),
                sample.pred_depth.depth.cpu().numpy(),
                sample.metainfo['cam_names'], self.depth_range, self.cmap)
            runner.visualizer.add_image(
                f'depth_{token}', mosaic, step=runner.iter)
