"""The command-line tools: help, and one clear line for bad input."""
import subprocess
import sys
from pathlib import Path

import pytest

from projects.bevscope.utils import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[1]


def run_tool(*args):
    return subprocess.run([sys.executable, *map(str, args)],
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


@pytest.mark.parametrize('tool', ['train.py', 'test.py'])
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


def test_unparsable_config(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('model = dict(\n')
    with pytest.raises(ConfigError, match='cannot parse config'):
        load_config(str(bad))
