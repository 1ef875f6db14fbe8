"""Surround-view depth maps of a BEVScope checkpoint, in mmdet3d's manner.

As mmdet3d's ``MonoDet3DInferencer``, on mmengine's ``BaseInferencer``::

    from projects.bevscope.apis import SurroundDepthInferencer, folder_inputs
    inferencer = SurroundDepthInferencer('configs/bevscope_bevformer.py',
                                         'work_dirs/.../epoch_20.pth')
    infos = folder_inputs(inferencer.cfg, 'my_rig')['dataset']
    depth = inferencer(infos)['predictions'][0]['depth']  # (N, H, W) m
"""
import copy
import os.path as osp
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Union

import numpy as np
import torch
from mmengine.config import Config
from mmengine.dataset import Compose, pseudo_collate
from mmengine.infer import BaseInferencer
from mmengine.registry import init_default_scope
from mmengine.runner import load_checkpoint
from mmengine.utils import import_modules_from_strings
from torch import nn

from ..utils import InferError, load_config

#: Transforms that load depth ground truth, dropped where there is none.
GT_LOADERS = ('LoadSparseDepth', 'LoadSurroundDenseDepth')
InputsType = Union[dict, Sequence[dict], torch.utils.data.Dataset]


def init_scope(cfg: Config) -> str:
    """Make the config's default scope current and import its
    ``custom_imports`` (registering BEVScope), as the Runner does.

    Returns:
        str: The scope.
    """
    scope = cfg.get('default_scope', 'mmdet3d')
    init_default_scope(scope)
    if cfg.get('custom_imports'):
        import_modules_from_strings(**cfg.custom_imports)
    return scope


def without_gt(pipeline: Sequence[dict]) -> List[dict]:
    """A test pipeline less the loading of depth ground truth."""
    return [t for t in pipeline if t['type'] not in GT_LOADERS]


class _Pipelined(torch.utils.data.Dataset):
    """Info dicts run through a pipeline, so a DataLoader can batch them."""

    def __init__(self, infos: List[dict], pipeline: Callable) -> None:
        self.infos = infos
        self.pipeline = pipeline

    def __len__(self) -> int:
        return len(self.infos)

    def __getitem__(self, idx: int) -> dict:
        return self.pipeline(copy.deepcopy(self.infos[idx]))


class SurroundDepthInferencer(BaseInferencer):
    """Depth maps of every camera of surround-view samples.

    Inputs are info dicts in the layout of the converters' (what
    ``SurroundDepthDataset.get_data_info`` returns, or
    :func:`~projects.bevscope.datasets.converters.image_folder_infos`),
    run through the config's test pipeline less its ground-truth loading;
    or a dataset whose items are already pipeline outputs (a
    ``SurroundDepthDataset``, which also loads the ground truth). The
    checkpoint is loaded strictly: one of another architecture is refused.

    Args:
        model (str | Config): The config, a file (with ``cfg_options``
            applied) or loaded.
        weights (str, optional): The checkpoint; None keeps the random
            initialisation (with mmengine's warning). Defaults to None.
        device (str, optional): Torch device; None picks mmengine's
            default (CUDA where there is one). Defaults to None.
        cfg_options (dict, optional): Config overrides, for a file.
            Defaults to None.
        show_progress (bool): A progress bar in :meth:`__call__`.
            Defaults to False.

    Raises:
        InferError: A missing or unreadable checkpoint, one of another
            architecture, or a device the model cannot go to.
    """
    preprocess_kwargs: set = {'num_workers'}
    forward_kwargs: set = set()
    visualize_kwargs: set = set()
    postprocess_kwargs: set = set()

    def __init__(self,
                 model: Union[str, Config],
                 weights: Optional[str] = None,
                 device: Optional[str] = None,
                 cfg_options: Optional[dict] = None,
                 show_progress: bool = False) -> None:
        cfg = load_config(model, cfg_options) if isinstance(model,
                                                            str) else model
        scope = init_scope(cfg)
        super().__init__(
            model=cfg,
            weights=weights,
            device=device,
            scope=scope,
            show_progress=show_progress)

    def _init_model(self, cfg: Config, weights: Optional[str],
                    device: str) -> nn.Module:
        """Build the config's model and load ``weights`` strictly."""
        from mmdet3d.registry import MODELS
        if weights is None:
            return super()._init_model(cfg, weights, device)
        if not osp.isfile(weights):
            raise InferError(f'checkpoint not found: {weights}')
        model = MODELS.build(cfg.model)
        try:
            load_checkpoint(
                model, weights, map_location='cpu', logger='current')
        except RuntimeError as err:
            raise InferError(f'checkpoint {weights} does not fit '
                             f'{cfg.filename}: {err}') from err
        except Exception as err:  # not a torch file, truncated, ...
            raise InferError(f'cannot read checkpoint {weights}: '
                             f'{type(err).__name__}: {err}') from err
        model.cfg = cfg
        try:
            return model.to(device).eval()
        except (RuntimeError, AssertionError) as err:
            raise InferError(f'device {device}: {err}') from err

    def _init_pipeline(self, cfg: Config) -> Callable:
        """The test pipeline less the loading of depth ground truth."""
        return Compose(without_gt(cfg.test_dataloader.dataset.pipeline))

    def _init_collate(self, cfg: Config) -> Callable:
        """``pseudo_collate``, what BEVScope's data preprocessor takes."""
        return pseudo_collate

    def _init_visualizer(self, cfg: Config) -> None:
        """None: the pictures are :class:`~projects.bevscope.visualization.
        SampleWriter`'s, which needs the network-input images."""
        return None

    @property
    def cam_names(self) -> List[str]:
        """The model's cameras, in order."""
        ds_cfg = self.cfg.test_dataloader.dataset
        return list(self.cfg.model.get('cam_names', ds_cfg.get('cam_names')))

    @property
    def eval_range(self) -> tuple:
        """The evaluation depth range of the config's test metric."""
        from mmdet3d.registry import METRICS
        evaluator = self.cfg.get('test_evaluator')
        if isinstance(evaluator, dict):
            metric = METRICS.build(copy.deepcopy(evaluator))
            if hasattr(metric, 'eval_max_depth'):
                return metric.eval_min_depth, metric.eval_max_depth
        return 0.1, 80.0

    def _inputs_to_list(self, inputs: InputsType) -> InputsType:
        """A dict as a one-item list; a list or a dataset as it is."""
        return [inputs] if isinstance(inputs, dict) else inputs

    def preprocess(self,
                   inputs: InputsType,
                   batch_size: int = 1,
                   num_workers: int = 0) -> Iterator[dict]:
        """Batches of pipeline outputs, loaded by a DataLoader.

        Args:
            inputs (list[dict] | Dataset): Info dicts (run through
                :attr:`pipeline`) or a dataset of pipeline outputs.
            batch_size (int): Samples per batch. Defaults to 1.
            num_workers (int): DataLoader worker processes (0: in this
                one). Defaults to 0.

        Yields:
            dict: A collated batch, the input of ``model.test_step``.
        """
        if not isinstance(inputs, torch.utils.data.Dataset):
            inputs = _Pipelined(list(inputs), self.pipeline)
        yield from torch.utils.data.DataLoader(
            inputs,
            batch_size=batch_size,
            num_workers=num_workers,
            shuffle=False,
            collate_fn=self.collate_fn)

    def visualize(self, inputs: list, preds: list, **kwargs) -> None:
        """None (see :meth:`_init_visualizer`)."""
        return None

    def postprocess(self,
                    preds: list,
                    visualization: Optional[list] = None,
                    return_datasamples: bool = False) -> Dict[str, list]:
        """The predictions as data samples or as plain dicts.

        Args:
            preds (list[Det3DDataSample]): With ``pred_depth``.
            visualization (list, optional): Unused (None).
            return_datasamples (bool): Return the data samples themselves.
                Defaults to False.

        Returns:
            dict: ``predictions``, per sample the data sample, or a dict of
            ``token``, ``cam_names`` and ``depth`` ((N, H, W) float32
            numpy, metres, at the network input resolution);
            ``visualization`` None.
        """
        if not return_datasamples:
            preds = [
                dict(
                    token=p.metainfo.get('token'),
                    cam_names=list(p.metainfo['cam_names']),
                    depth=p.pred_depth.depth.float().cpu().numpy().astype(
                        np.float32)) for p in preds
            ]
        return dict(predictions=preds, visualization=visualization)
