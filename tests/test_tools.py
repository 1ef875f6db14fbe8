"""The command-line tools: help, and one clear line for bad input."""
import argparse
import copy
import subprocess
import sys
from pathlib import Path
from urllib.error import URLError

import pytest

from projects.bevscope.utils import (ConfigError, download_failure_message,
                                     load_config, remote_checkpoints)
import tiny

ROOT = Path(__file__).resolve().parents[1]
PAPER_CONFIG = ROOT / 'configs' / 'bevscope_bevformer.py'
# setuptools >= 80 warns when mmengine imports pkg_resources; not ours
NO_SETUPTOOLS_WARNING = 'ignore:pkg_resources is deprecated:UserWarning'


def run_tool(*args):
    return subprocess.run(
        [sys.executable, '-W', NO_SETUPTOOLS_WARNING, *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300)


@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / 'tiny.py'
    path.write_text('model = dict(type="X", backbone=dict(depth=18))\n'
                    'stages = [dict(lr=0.1), dict(lr=0.2)]\n')
    return path


@pytest.mark.parametrize('tool', ['train.py', 'test.py', 'bev_reliance.py'])
def test_help(tool):
    result = run_tool(f'tools/{tool}', '--help')
    assert result.returncode == 0, result.stderr
    assert '--cfg-options' in result.stdout


def test_missing_config_is_one_line(tmp_path):
    missing = tmp_path / 'nope.py'
    result = run_tool('tools/train.py', missing)
    assert result.returncode != 0
    assert result.stderr.strip() == f'error: config file not found: {missing}'


def test_mistyped_override_is_one_line(tiny_config):
    result = run_tool('tools/train.py', tiny_config, '--cfg-options',
                      'model.backbone.detph=34')
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert 'model.backbone.detph' in lines[0] and 'depth' in lines[0]


def test_missing_checkpoint_is_one_line(tiny_config, tmp_path):
    result = run_tool('tools/test.py', tiny_config, tmp_path / 'none.pth')
    assert result.returncode != 0
    assert result.stderr.strip() == (
        f'error: checkpoint not found: {tmp_path / "none.pth"}')


def test_load_config_checks_every_override(tiny_config):
    cfg = load_config(
        str(tiny_config), {
            'model.backbone.depth': 34,
            'stages.1.lr': 0.5
        })
    assert cfg.model.backbone.depth == 34 and cfg.stages[1].lr == 0.5
    with pytest.raises(ConfigError, match='no index 2'):
        load_config(str(tiny_config), {'stages.2.lr': 0.5})
    with pytest.raises(ConfigError, match='no key "typo"'):
        load_config(str(tiny_config), {'model.typo': 1})
    with pytest.raises(ConfigError, match='of type int'):
        load_config(str(tiny_config), {'model.backbone.depth.x': 1})


SYNTHETIC_CONFIG = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'


def test_new_keys_the_built_classes_take_are_accepted():
    """A key the config lacks but the entry's class takes, at each depth:
    the Runner's own keys, BEVScope's, a base class's through **kwargs
    (mmengine's BaseDataset), torch's DataLoader and a nested backbone's."""
    overrides = {
        'find_unused_parameters': True,
        'model.zero_bev': True,
        'train_dataloader.dataset.indices': 8,
        'train_dataloader.num_batch_per_epoch': 2,
        'train_dataloader.pin_memory': True,
        'model.pose_net.encoder.with_cp': True,
        'custom_hooks.1.depth_range': [1.0, 50.0],
    }
    cfg = load_config(str(SYNTHETIC_CONFIG), overrides)
    for key, value in overrides.items():
        node = cfg
        for part in key.split('.'):
            node = node[int(part)] if part.isdigit() else node[part]
        assert node == value, key


@pytest.mark.parametrize('key, hint', [
    ('find_unused_parameter', 'find_unused_parameters'),
    ('model.zero_bevv', 'zero_bev'),
    ('train_dataloader.dataset.indice', 'indices'),
    ('train_dataloader.pin_memroy', 'pin_memory'),
    ('model.pose_net.encoder.with_cpp', 'with_cp'),
])
def test_typos_of_new_keys_are_refused_with_the_right_name(key, hint):
    with pytest.raises(ConfigError) as err:
        load_config(str(SYNTHETIC_CONFIG), {key: True})
    message = str(err.value)
    assert f'key "{key}"' in message and message.endswith('?'), message
    assert hint in message.split('did you mean')[1].strip(' ?').split(', ')


def test_the_runner_keys_are_what_mmengine_reads():
    """RUNNER_CFG_KEYS and DATALOADER_KEYS name keys mmengine's Runner
    really reads (they are not its constructor's arguments)."""
    import inspect

    from mmengine.runner import Runner

    from projects.bevscope.utils.config import DATALOADER_KEYS, RUNNER_CFG_KEYS
    source = inspect.getsource(Runner)
    for key in RUNNER_CFG_KEYS:
        assert f"self.cfg.get('{key}'" in source, key
    loader = inspect.getsource(Runner.build_dataloader)
    for key in DATALOADER_KEYS:
        assert f"'{key}'" in loader, key


def test_train_accepts_the_smoke_run_options(tmp_path):
    """The README's smoke run and find_unused_parameters, through the
    tool's own parser."""
    train = tiny.load_tool('train.py')
    args = train.parse_args([
        str(SYNTHETIC_CONFIG), '--work-dir',
        str(tmp_path), '--cfg-options', 'train_dataloader.dataset.indices=4',
        'train_cfg.max_epochs=1', 'train_cfg.val_interval=1',
        'val_dataloader.dataset.indices=2', 'find_unused_parameters=True'
    ])
    cfg = train.build_config(args)
    assert cfg.train_dataloader.dataset.indices == 4
    assert cfg.val_dataloader.dataset.indices == 2
    assert cfg.train_cfg.max_epochs == 1 and cfg.train_cfg.val_interval == 1
    assert cfg.find_unused_parameters is True


def test_unparsable_config(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('model = dict(\n')
    with pytest.raises(ConfigError, match='cannot parse config'):
        load_config(str(bad))


def test_train_without_prepared_data_prints_the_message_alone(tmp_path):
    root = f'{tmp_path / "nuscenes"}/'
    result = run_tool('tools/train.py', PAPER_CONFIG, '--work-dir',
                      tmp_path / 'work', '--cfg-options',
                      f'train_dataloader.dataset.data_root={root}',
                      f'val_dataloader.dataset.data_root={root}')
    assert result.returncode == 1
    # a data root that does not exist (a typo) is named as such, not given
    # to create_data.py
    assert result.stderr == (
        f'error: data root {root} (train_dataloader) not found; check the '
        f'path: data_root is the nuScenes folder (with samples/ and '
        f'v1.0-*/), in which python tools/create_data.py nuscenes '
        f'--root-path <that folder> writes the info files\n')
    assert result.stdout == ''
    assert not (tmp_path / 'work').exists()


def test_test_without_prepared_val_data_is_one_line(tmp_path):
    ckpt = tmp_path / 'model.pth'
    ckpt.write_bytes(b'')
    missing = tmp_path / 'none_val.pkl'
    # the data root exists: the message is the command that makes the file
    with pytest.raises(SystemExit) as err:
        tiny.load_tool('test.py').main([
            str(PAPER_CONFIG),
            str(ckpt), '--work-dir',
            str(tmp_path / 'work'), '--cfg-options',
            f'test_dataloader.dataset.ann_file={missing}',
            f'test_dataloader.dataset.data_root={tmp_path}/'
        ])
    assert err.value.code == (
        f'error: info file {missing} (test_dataloader) not found; create it '
        f'with python tools/create_data.py nuscenes --root-path {tmp_path}/')


@pytest.fixture
def empty_hub(tmp_path, monkeypatch):
    """An empty torch hub cache, and no way to reach the network."""
    monkeypatch.setenv('TORCH_HOME', str(tmp_path / 'torch'))
    for key in ('https_proxy', 'HTTPS_PROXY', 'http_proxy', 'HTTP_PROXY'):
        monkeypatch.setenv(key, 'http://127.0.0.1:9')  # refuses connections
    for key in ('no_proxy', 'NO_PROXY'):
        monkeypatch.delenv(key, raising=False)
    return tmp_path / 'torch' / 'hub' / 'checkpoints'


def test_paper_weights_hint_names_files_cache_and_options(empty_hub):
    cfg = load_config(str(PAPER_CONFIG))
    message = download_failure_message(cfg, URLError('no network'))
    options = 'model.backbone.init_cfg=None model.pose_net.pretrained=None'
    assert message == (
        'cannot download the pretrained weights torchvision://resnet34 '
        '(resnet34-b627a593.pth), torchvision://resnet18 '
        f'(resnet18-f37072fd.pth): no network; put the file(s) into '
        f'{empty_hub}/ or start from random weights with --cfg-options '
        f'{options}')
    # the options it gives are accepted and leave nothing to download
    overrides = dict(item.split('=') for item in options.split())
    cfg = load_config(str(PAPER_CONFIG), {k: None for k in overrides})
    assert remote_checkpoints(cfg) == []
    # a cached file is not asked for; all cached: not a download problem
    empty_hub.mkdir(parents=True)
    (empty_hub / 'resnet34-b627a593.pth').write_bytes(b'')
    cfg = load_config(str(PAPER_CONFIG))
    message = download_failure_message(cfg, URLError('x'))
    assert 'resnet34' not in message and 'resnet18-f37072fd.pth' in message
    (empty_hub / 'resnet18-f37072fd.pth').write_bytes(b'')
    assert download_failure_message(cfg, URLError('x')) == ''


def test_train_without_network_says_which_weights(synthetic_infos, empty_hub,
                                                  tmp_path):
    """The real download path: the Runner builds, init_weights fetches."""
    config = tmp_path / 'pretrained.py'
    base = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'
    data = dict(data_root=synthetic_infos['data_root'])
    config.write_text(
        f'_base_ = [{str(base)!r}]\n'
        'model = dict(backbone=dict(init_cfg=dict(\n'
        '    _delete_=True, type="Pretrained",\n'
        '    checkpoint="torchvision://resnet18")))\n'
        f'train_dataloader = dict(num_workers=0, persistent_workers=False,\n'
        f'    dataset=dict(ann_file={synthetic_infos["train"]!r}, **{data}))\n'
        f'val_dataloader = dict(num_workers=0, persistent_workers=False,\n'
        f'    dataset=dict(ann_file={synthetic_infos["val"]!r}, **{data}))\n'
        'test_dataloader = val_dataloader\n')
    with pytest.raises(SystemExit) as err:
        tiny.load_tool('train.py').main(
            [str(config), '--work-dir',
             str(tmp_path / 'work')])
    message = err.value.code
    assert message.startswith(
        'error: cannot download the pretrained weights '
        'torchvision://resnet18 (resnet18-f37072fd.pth): ')
    assert message.endswith(
        f'; put the file(s) into {empty_hub}/ or start from random weights '
        f'with --cfg-options model.backbone.init_cfg=None')
    assert '\n' not in message


def test_amp_selects_the_wrapper_for_the_device(monkeypatch, capsys):
    tool = tiny.load_tool('train.py')
    args = tool.parse_args([str(PAPER_CONFIG), '--amp'])
    assert isinstance(args, argparse.Namespace)
    cfg = tool.build_config(args)  # this machine: CUDA, bf16 CPU or neither
    assert cfg.optim_wrapper.optimizer.type == 'Adam'
    assert cfg.optim_wrapper.type in ('BEVScopeAmpOptimWrapper',
                                      'CPUBF16OptimWrapper', 'OptimWrapper')
    base = tool.build_config(tool.parse_args([str(PAPER_CONFIG)]))
    assert base.optim_wrapper.type == 'OptimWrapper'
    # CUDA: float16 with the scaler that skips a step without gradients
    cfg = copy.deepcopy(base)
    tool.set_amp(cfg, cuda=True)
    assert cfg.optim_wrapper.type == 'BEVScopeAmpOptimWrapper'
    assert cfg.optim_wrapper.loss_scale == 'dynamic'
    # a CPU with native bf16: autocast, no scaler
    capsys.readouterr()
    cfg = copy.deepcopy(base)
    tool.set_amp(cfg, cuda=False, cpu_support=(True, 'native bf16 (x)'))
    assert cfg.optim_wrapper.type == 'CPUBF16OptimWrapper'
    assert 'loss_scale' not in cfg.optim_wrapper
    assert 'bf16 autocast on the CPU' in capsys.readouterr().err
    # a CPU without: float32 and one line saying why
    cfg = copy.deepcopy(base)
    tool.set_amp(cfg, cuda=False, cpu_support=(False, 'no native bf16'))
    assert cfg.optim_wrapper.type == 'OptimWrapper'
    err = capsys.readouterr().err
    assert err == '--amp: no native bf16; training in float32\n'


def test_scale_tail_reads_the_metric_rows(tmp_path, capsys):
    """Per-camera means and factors, and the worst images first, from
    rows as ``SurroundDepthMetric(per_image_file=...)`` writes them."""
    tool = tiny.load_tool('scale_tail.py')
    header = ('token,camera,gt,dynamic,num_used,gt_median,pred_median,'
              'median_ratio,abs_rel_median,sq_rel_median,'
              'abs_rel_scale_aware,sq_rel_scale_aware\n')
    rows = [
        ('s1', 'CAM_FRONT', 'dense', 20, 19, 1.05, 0.1, 0.12),
        ('s2', 'CAM_FRONT', 'dense', 10, 11, 0.9, 0.2, 0.16),
        ('s1', 'CAM_BACK_RIGHT', 'dense', 5, 35, 0.14, 0.5, 5.7),
        ('s2', 'CAM_BACK_RIGHT', 'dense', 6, 6, 1.0, 0.1, 0.1),
        ('s1', 'CAM_FRONT', 'lidar', 20, 19, 1.05, 0.3, 0.3),
    ]
    path = tmp_path / 'per_image.csv'
    path.write_text(header + ''.join(
        f'{t},{c},{g},False,100,{gm},{pm},{r},{a},0,{s},0\n'
        for t, c, g, gm, pm, r, a, s in rows))
    dense = tool.load_rows(str(path))
    assert len(dense) == 4  # dense is read where the file has it
    table = tool.per_camera(dense)
    assert table['CAM_FRONT']['abs_rel'] == pytest.approx(0.15)
    assert table['CAM_FRONT']['scale_aware'] == pytest.approx(0.14)
    assert table['CAM_BACK_RIGHT']['ratio_min'] == pytest.approx(0.14)
    assert table['CAM_BACK_RIGHT']['ratio_median'] == pytest.approx(0.57)
    assert table['CAM_FRONT']['gt_median'] == pytest.approx(15)
    tool.main([str(path), '--worst', '2'])
    out = capsys.readouterr().out
    worst = [
        ln for ln in out.splitlines()
        if ln.startswith('| s') and not ln.startswith('| sample')
    ]
    assert worst[0].startswith('| s1 | CAM_BACK_RIGHT | 5.700 |')
    assert worst[1].startswith('| s2 | CAM_FRONT | 0.160 |')
    assert len(tool.load_rows(str(path), 'lidar')) == 1
    with pytest.raises(SystemExit, match='no rows of gt'):
        tool.load_rows(str(path), 'radar')
    bad = tmp_path / 'bad.csv'
    bad.write_text('token,camera\ns1,CAM_FRONT\n')
    with pytest.raises(SystemExit, match='lacks the columns'):
        tool.load_rows(str(bad))
