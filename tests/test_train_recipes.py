"""Recipes of the README and docs that train: they run as written.

docs/visualisation.md's TensorBoard config, trained with the README's
smoke-run options through ``tools/train.py``: one epoch of the first 4
samples, one validation on 2, an events file with the losses, the metrics
and the depth mosaics.
"""
import json
from pathlib import Path

import pytest
from mmdet3d.registry import DATASETS

import tiny

ROOT = Path(__file__).resolve().parents[1]


def docs_block(path: Path, needle: str) -> str:
    """The indented code block of a Markdown file that holds ``needle``,
    its indentation removed."""
    blocks, current = [], []
    for line in path.read_text().splitlines() + ['']:
        if line.startswith('    ') or (current and not line.strip()):
            current.append(line[4:])
        elif current:
            blocks.append('\n'.join(current).strip('\n') + '\n')
            current = []
    found = [b for b in blocks if needle in b]
    assert len(found) == 1, f'{needle} in {len(found)} blocks of {path}'
    return found[0]


def readme_smoke_options() -> list:
    """The ``--cfg-options`` of the README's smoke run."""
    block = docs_block(ROOT / 'README.md', 'dataset.indices=')
    return block.split('--cfg-options', 1)[1].replace('\\', ' ').split()


def events(run_dir: Path) -> dict:
    """Scalar steps and image tags of the TensorBoard events files."""
    from tensorboard.backend.event_processing.event_accumulator import \
        EventAccumulator
    files = list(run_dir.glob('*/vis_data/events.out.tfevents.*'))
    assert len(files) == 1, files
    acc = EventAccumulator(str(files[0]), size_guidance={'images': 0})
    acc.Reload()
    tags = acc.Tags()
    return dict(
        loss=[e.step for e in acc.Scalars('loss')]
        if 'loss' in tags['scalars'] else [],
        scalars=tags['scalars'],
        images=tags['images'])


def test_tensorboard_recipe_trains_the_smoke_run(synthetic_infos, tmp_path):
    pytest.importorskip(
        'tensorboard',
        reason='TensorboardVisBackend needs the tensorboard package')
    recipe = docs_block(ROOT / 'docs' / 'visualisation.md',
                        'TensorboardVisBackend')
    base = "'./bevscope_bevformer_synthetic.py'"
    assert base in recipe, recipe
    path = tmp_path / 'tensorboard.py'
    path.write_text(
        recipe.replace(base, repr(str(ROOT / 'configs' / base[3:-1]))))
    cfg = tiny.synthetic_config(str(path), synthetic_infos)
    for split in ('train', 'val'):
        cfg[f'{split}_dataloader'].update(
            num_workers=0, persistent_workers=False)
    cfg.default_hooks.logger.interval = 1
    config = tmp_path / 'tensorboard_tiny.py'
    cfg.dump(str(config))
    options = readme_smoke_options()
    assert 'train_dataloader.dataset.indices=4' in options, options
    tiny.load_tool('train.py').main([
        str(config), '--work-dir',
        str(tmp_path / 'work'), '--cfg-options', *options
    ])
    # one epoch of the first 4 samples (the tiny world may have fewer)
    steps = list(
        range(1,
              1 + min(4, len(DATASETS.build(cfg.train_dataloader.dataset)))))
    logged = events(tmp_path / 'work')
    assert logged['loss'] == steps, logged
    assert 'depth/abs_rel' in logged['scalars'], logged
    # SurroundDepthVisHook's mosaics of the 2 val samples
    assert len([t for t in logged['images'] if t.startswith('depth_')]) == 2
    # the local backend still writes beside it
    scalars, = (tmp_path / 'work').glob('*/vis_data/scalars.json')
    rows = [json.loads(line) for line in scalars.read_text().splitlines()]
    assert [r['step'] for r in rows if 'loss' in r] == steps
