"""The dataset base configs parse, build and load the synthetic world."""
from pathlib import Path

import pytest
from mmdet3d.registry import DATASETS
from mmengine.dataset import Compose
from mmengine.registry import init_default_scope

from projects.bevscope.utils import load_config

BASE = Path(__file__).resolve().parents[2] / 'configs' / '_base_' / 'datasets'
CONFIGS = ['nuscenes_surround.py', 'synthetic_surround.py']


@pytest.mark.parametrize('name', CONFIGS)
def test_dataset_config_parses_and_pipelines_build(name):
    cfg = load_config(str(BASE / name))
    init_default_scope('mmdet3d')
    for split in ('train', 'val', 'test'):
        loader = cfg[f'{split}_dataloader']
        dataset = loader.dataset
        assert dataset.type == 'SurroundDepthDataset'
        assert dataset.data_root == cfg.data_root
        assert not Path(dataset.ann_file).is_absolute()
        assert len(Compose(dataset.pipeline).transforms) == len(
            dataset.pipeline)
        sizes = [
            t['size'] for t in dataset.pipeline
            if t['type'] == 'SurroundResizeCrop'
        ]
        assert sizes == [cfg.img_size]
    assert cfg.val_evaluator.type == 'SurroundDepthMetric'


def test_synthetic_config_loads_generated_data(synthetic_infos):
    cfg = load_config(str(BASE / 'synthetic_surround.py'))
    init_default_scope('mmdet3d')
    for split, role in (('train', 'train'), ('val', 'val')):
        dataset_cfg = cfg[f'{split}_dataloader'].dataset
        dataset_cfg.update(
            data_root=synthetic_infos['data_root'],
            ann_file=synthetic_infos[role])
        dataset = DATASETS.build(dataset_cfg)
        out = dataset[0]
        num_frames = len(dataset_cfg.frame_ids) + bool(
            dataset_cfg.get('history_frame'))
        assert out['inputs']['imgs'].shape == (len(dataset_cfg.cam_names),
                                               num_frames, 3, *cfg.img_size)
        if split == 'val':
            assert len(out['data_samples'].gt_depth) == len(
                dataset_cfg.cam_names)
