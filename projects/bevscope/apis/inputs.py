"""The samples to predict: of a converted split, or of camera folders.

Each function returns the inputs of :class:`SurroundDepthInferencer` with
the output folder name and picture title of every sample, as
``tools/infer.py`` writes them.
"""
import copy
import os.path as osp
from typing import Dict, Optional, Sequence

import numpy as np
import torch
from mmengine.config import Config
from mmengine.dataset import Compose
from mmengine.fileio import load

from ..datasets.converters import image_folder_infos, info_filename
from ..utils import InferError, missing_info_message
from .surround_depth_inferencer import without_gt


def sample_folder(frame_idx: int, token: str) -> str:
    """A sample's output folder, ``<keyframe index>_<token>``.

    The index is zero-padded to three digits (a nuScenes scene has ~40
    keyframes), so that a listing of a scene's folders is in time order.
    """
    return f'{int(frame_idx):03d}_{token}'


def checkpoint_name(path: str) -> str:
    """A checkpoint as a title names it: its folder and file name."""
    path = osp.normpath(path)
    return osp.join(osp.basename(osp.dirname(path)), osp.basename(path))


def scene_names(data_root: str, version: Optional[str]) -> Dict[str, str]:
    """Scene token -> name from the nuScenes tables, if they are there."""
    path = osp.join(data_root, version or '', 'scene.json')
    if not version or not osp.isfile(path):
        return {}
    return {s['token']: s['name'] for s in load(path)}


def _message(err: Exception) -> str:
    """An exception's message (KeyError's without the quotes)."""
    return str(err.args[0]) if isinstance(err, KeyError) else str(err)


def split_inputs(cfg: Config,
                 split: str = 'val',
                 data_root: Optional[str] = None,
                 sample_tokens: Optional[Sequence[str]] = None,
                 scene: Optional[str] = None,
                 num_samples: Optional[int] = None,
                 checkpoint: str = '') -> Dict:
    """The chosen samples of a converted split, in order.

    At most one of ``sample_tokens``, ``scene`` and ``num_samples``; none
    gives the whole split.

    Args:
        cfg (Config): The config (its test dataset).
        split (str): Info file ``bevscope_infos_<split>.pkl``. Defaults to
            'val'.
        data_root (str, optional): Instead of the config's. Defaults to
            None.
        sample_tokens (Sequence[str], optional): These samples.
        scene (str, optional): Every sample of a scene (name or token), in
            time order.
        num_samples (int, optional): This many samples evenly spaced over
            the split.
        checkpoint (str): Named in the titles. Defaults to ''.

    Returns:
        dict: ``dataset`` (a torch Subset of the ``SurroundDepthDataset``,
        with ground truth where the split has it), ``names`` (output folder
        per item), ``titles`` and ``scene`` (the scene name or None).

    Raises:
        InferError: A missing info file, an unknown token or scene.
    """
    from mmdet3d.registry import DATASETS
    ds_cfg = copy.deepcopy(cfg.test_dataloader.dataset)
    if data_root:
        ds_cfg.data_root = data_root
    ds_cfg.ann_file = info_filename('bevscope', split)
    ann_file = osp.join(ds_cfg.data_root, ds_cfg.ann_file)
    if not osp.isfile(ann_file):
        raise InferError(
            missing_info_message(ann_file, ds_cfg.data_root,
                                 f'split "{split}"'))
    try:
        dataset = DATASETS.build(ds_cfg)
    except (ValueError, KeyError, FileNotFoundError) as err:
        raise InferError(_message(err)) from err
    if not dataset.metainfo.get('has_sparse_depth', True):
        dataset.pipeline = Compose(without_gt(ds_cfg.pipeline))
    infos = [dataset.get_data_info(i) for i in range(len(dataset))]
    tokens = [info['token'] for info in infos]
    scenes = scene_names(ds_cfg.data_root, dataset.metainfo.get('version'))
    scene_name = None
    if sample_tokens:
        missing = [t for t in sample_tokens if t not in tokens]
        if missing:
            raise InferError(
                f'sample token(s) {missing} not in {ann_file} ({len(tokens)} '
                f'samples of split "{split}")')
        indices = [tokens.index(t) for t in sample_tokens]
    elif scene:
        token = {v: k for k, v in scenes.items()}.get(scene, scene)
        indices = [
            i for i, info in enumerate(infos) if info['scene_token'] == token
        ]
        if not indices:
            present = sorted({
                scenes.get(i['scene_token'], i['scene_token'])
                for i in infos
            })
            raise InferError(f'scene "{scene}" not in {ann_file} '
                             f'(split "{split}" has {present})')
        indices.sort(key=lambda i: infos[i]['frame_idx'])
        scene_name = scenes.get(token, token)
    elif num_samples:
        count = min(num_samples, len(infos))
        indices = sorted(
            {int(i)
             for i in np.linspace(0,
                                  len(infos) - 1, count).round()})
    else:
        indices = list(range(len(infos)))
    titles = [
        f'{scenes.get(infos[i]["scene_token"], infos[i]["scene_token"])}  '
        f'keyframe {infos[i]["frame_idx"]}  checkpoint {checkpoint}\n'
        f'sample {tokens[i]}' for i in indices
    ]
    return dict(
        dataset=torch.utils.data.Subset(dataset, indices),
        names=[
            sample_folder(infos[i]['frame_idx'], tokens[i]) for i in indices
        ],
        titles=titles,
        scene=scene_name)


def folder_inputs(cfg: Config,
                  folder: str,
                  calib: Optional[str] = None,
                  checkpoint: str = '') -> Dict:
    """The frames of one's own camera folders
    (:func:`~projects.bevscope.datasets.converters.image_folder_infos`).

    Args:
        cfg (Config): The config (its cameras and frames).
        folder (str): One sub-folder per camera of the config.
        calib (str, optional): The calibration file. Defaults to
            ``<folder>/calibration.json``.
        checkpoint (str): Named in the titles. Defaults to ''.

    Returns:
        dict: As :func:`split_inputs`, ``dataset`` the info dicts.
    """
    ds_cfg = cfg.test_dataloader.dataset
    frame_ids = list(ds_cfg.get('frame_ids', [0]))
    if ds_cfg.get('history_frame'):  # a named frame (the temporal BEV's)
        frame_ids.append(ds_cfg.history_frame)
    infos = image_folder_infos(
        folder,
        cfg.model.get('cam_names', ds_cfg.get('cam_names')),
        frame_ids,
        calib=calib)
    names = [info['token'] for info in infos]
    return dict(
        dataset=infos,
        names=names,
        titles=[f'{folder}  {n}  checkpoint {checkpoint}' for n in names],
        scene=None)
