"""Every user-facing config parses, and its parts build from the registries.

The list of configs is collected from the folder, so a new config is tested
the moment it is added.
"""
from pathlib import Path

import pytest
from mmengine.dataset import Compose
from mmengine.registry import init_default_scope

from projects.bevscope.utils import load_config

CONFIG_ROOT = Path(__file__).resolve().parents[1] / 'configs'
CONFIGS = sorted(
    p for p in CONFIG_ROOT.rglob('*.py') if '_base_' not in p.parts)


def test_configs_exist():
    assert CONFIGS, f'no configs found under {CONFIG_ROOT}'


@pytest.fixture(params=CONFIGS, ids=lambda p: str(p.relative_to(CONFIG_ROOT)))
def cfg(request):
    cfg = load_config(str(request.param))
    imports = cfg.get('custom_imports', {}).get('imports')
    assert imports == ['projects.bevscope']
    init_default_scope(cfg.get('default_scope', 'mmdet3d'))
    return cfg


def test_model_builds(cfg):
    from mmdet3d.registry import MODELS
    model = MODELS.build(cfg.model)
    assert sum(p.numel() for p in model.parameters()) > 0


def test_pipelines_build(cfg):
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        pipeline = cfg[loader].dataset.pipeline
        assert len(Compose(pipeline).transforms) == len(pipeline), loader


def test_evaluators_build(cfg):
    from mmdet3d.registry import METRICS
    for key in ('val_evaluator', 'test_evaluator'):
        metrics = cfg[key]
        if not isinstance(metrics, list):
            metrics = [metrics]
        for metric in metrics:
            assert METRICS.build(metric) is not None
