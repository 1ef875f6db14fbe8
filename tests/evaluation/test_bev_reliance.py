"""BEV reliance: the arithmetic, the three configs, the tool end to end."""
import json
from pathlib import Path

import pytest
import torch
from mmdet3d.registry import MODELS
from mmengine.registry import init_default_scope

from projects.bevscope.evaluation.bev_reliance import (bev_reliance,
                                                       control_configs,
                                                       format_reliance,
                                                       reliance_summary)
from projects.bevscope.utils import load_config
import tiny

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'


def metrics(median, scale_aware):
    return {
        'depth/abs_rel': median,
        'depth/scale_aware/abs_rel': scale_aware,
        'depth/rmse': 1.0
    }


def test_reliance_is_the_relative_abs_rel_change():
    assert bev_reliance(0.2, 0.25) == pytest.approx(0.25)
    assert bev_reliance(0.25, 0.2) == pytest.approx(-0.2)
    assert bev_reliance(0.3, 0.3) == 0
    with pytest.raises(ValueError, match='> 0'):
        bev_reliance(0.0, 0.1)


def test_summary_of_three_evaluations():
    summary = reliance_summary(
        dict(
            own=metrics(0.2, 0.4),
            swapped=metrics(0.22, 0.38),
            zeroed=metrics(0.3, 0.4)))
    assert summary['abs_rel']['swapped'] == dict(median=0.22, scale_aware=0.38)
    rel = summary['reliance']
    assert rel['swapped']['median'] == pytest.approx(0.1)
    assert rel['swapped']['scale_aware'] == pytest.approx(-0.05)
    assert rel['zeroed']['median'] == pytest.approx(0.5)
    assert rel['zeroed']['scale_aware'] == 0
    table = format_reliance(summary)
    assert '| swapped | 0.2200 | 0.3800 |' in table
    assert '+10.00%' in table and '-5.00%' in table and '+50.00%' in table


def test_control_configs():
    cfg = load_config(str(CONFIG))
    cfg.work_dir = 'work_dirs/x'
    runs = control_configs(cfg, seed=4)
    assert list(runs) == ['own', 'swapped', 'zeroed']
    flags = {
        name: (run.model.swap_bev, run.model.zero_bev,
               run.test_dataloader.dataset.bev_swap_seed)
        for name, run in runs.items()
    }
    assert flags == dict(
        own=(False, False, None),
        swapped=(True, False, 4),
        zeroed=(False, True, None))
    assert runs['zeroed'].work_dir == 'work_dirs/x/zeroed'
    assert 'swap_bev' not in cfg.model  # the given config is left alone
    camera_only = load_config(
        str(ROOT / 'configs' / 'bevscope_camera-only_synthetic.py'))
    with pytest.raises(ValueError, match='no bev_encoder'):
        control_configs(camera_only)


@pytest.fixture
def tiny_run(synthetic_infos, tmp_path):
    """The synthetic config with a tiny random model on the tiny world."""
    init_default_scope('mmdet3d')
    cfg = load_config(str(CONFIG))
    cfg.merge_from_dict(dict(model=tiny.synthetic_overrides()))
    loader = cfg.test_dataloader
    loader.num_workers, loader.persistent_workers = 0, False
    loader.dataset.data_root = synthetic_infos['data_root']
    loader.dataset.ann_file = synthetic_infos['val']
    loader.dataset.pipeline = [
        dict(t, size=(64, 96)) if t.type == 'SurroundResizeCrop' else t
        for t in loader.dataset.pipeline if t.type != 'LoadSurroundDenseDepth'
    ]
    cfg.test_evaluator = dict(type='SurroundDepthMetric')
    cfg.dump(str(tmp_path / 'tiny.py'))
    torch.manual_seed(0)
    model = MODELS.build(cfg.model)
    model.init_weights()
    torch.save(dict(state_dict=model.state_dict()), tmp_path / 'tiny.pth')
    return tmp_path


def test_tool_errors_are_one_line(tmp_path):
    tool = tiny.load_tool('bev_reliance')
    missing = tmp_path / 'none.pth'
    with pytest.raises(
            SystemExit, match=f'^error: checkpoint not found: {missing}$'):
        tool.main([str(CONFIG), str(missing)])
    ckpt = tmp_path / 'some.pth'
    ckpt.write_bytes(b'')
    camera_only = ROOT / 'configs' / 'bevscope_camera-only_synthetic.py'
    with pytest.raises(SystemExit, match='^error: .*no bev_encoder'):
        tool.main([str(camera_only), str(ckpt)])


def test_tool_end_to_end(tiny_run, capsys):
    tool = tiny.load_tool('bev_reliance')
    out = tiny_run / 'reliance.json'
    tool.main([
        str(tiny_run / 'tiny.py'),
        str(tiny_run / 'tiny.pth'), '--work-dir',
        str(tiny_run / 'work'), '--out',
        str(out)
    ])
    summary = json.loads(out.read_text())
    abs_rel = {
        name: m['depth/abs_rel']
        for name, m in summary['metrics'].items()
    }
    assert list(abs_rel) == ['own', 'swapped', 'zeroed']
    assert summary['reliance']['swapped']['median'] == pytest.approx(
        (abs_rel['swapped'] - abs_rel['own']) / abs_rel['own'])
    assert summary['reliance']['zeroed']['median'] == pytest.approx(
        (abs_rel['zeroed'] - abs_rel['own']) / abs_rel['own'])
    # another sample's BEV changes the random model's depth
    assert abs_rel['swapped'] != abs_rel['own']
    printed = capsys.readouterr().out
    assert 'bev_reliance (swapped vs own)' in printed
    for name in ('own', 'swapped', 'zeroed'):
        assert (tiny_run / 'work' / name).is_dir()
