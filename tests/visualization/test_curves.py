"""Learning curves read from mmengine's scalars.json, banded over seeds."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from projects.bevscope.visualization.curves import (band, curve, plot_curves,
                                                    read_val_records)

ROOT = Path(__file__).resolve().parents[2]


def write_run(work_dir: Path, folders):
    """scalars.json files as mmengine writes them: train and val lines."""
    for name, lines in folders.items():
        path = work_dir / name / 'vis_data' / 'scalars.json'
        path.parent.mkdir(parents=True)
        path.write_text(''.join(json.dumps(x) + '\n' for x in lines))
    return str(work_dir)


def train(it, epoch):
    return dict(lr=1e-4, loss=0.05, epoch=epoch, iter=it, step=it)


def val(step, value, **extra):
    return dict({'depth/abs_rel': value, 'step': step}, **extra)


def test_validations_in_order_a_resumed_run_replaces_its_steps(tmp_path):
    run = write_run(
        tmp_path,
        {
            '20260101_000000': [
                train(10, 1),
                val(1, 0.5, train_iter=42),
                val(2, 0.4, train_iter=84),
                val(3, 0.9, train_iter=126)
            ],
            # resumed from epoch 2: epoch 3 again, then 4
            '20260101_010000':
            [val(3, 0.35, train_iter=126),
             val(4, 0.3, train_iter=168)]
        })
    iters, values = curve(read_val_records(run), 'depth/abs_rel')
    assert iters.tolist() == [42, 84, 126, 168]
    assert values.tolist() == [0.5, 0.4, 0.35, 0.3]


def test_validation_without_train_iter_needs_iters_per_epoch(tmp_path):
    run = write_run(tmp_path, {'a': [train(10, 1), val(1, 0.5), val(2, 0.4)]})
    with pytest.raises(ValueError, match='iters_per_epoch'):
        read_val_records(run)
    iters, _ = curve(
        read_val_records(run, iters_per_epoch=42), 'depth/abs_rel')
    assert iters.tolist() == [42, 84]


def test_missing_inputs_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match='scalars.json'):
        read_val_records(str(tmp_path))
    run = write_run(tmp_path / 'r', {'a': [val(1, 0.5, train_iter=4)]})
    with pytest.raises(KeyError, match='depth/abs_rel'):
        curve(read_val_records(run), 'scale_aware/abs_rel')
    bad = tmp_path / 'b' / 'x' / 'vis_data'
    bad.mkdir(parents=True)
    (bad / 'scalars.json').write_text('{"step": 1}\nnot json\n')
    with pytest.raises(ValueError, match='scalars.json:2'):
        read_val_records(str(tmp_path / 'b'))


def test_band_over_seeds_uses_the_common_iterations():
    a = (np.array([42., 84., 126.]), np.array([0.5, 0.4, 0.3]))
    b = (np.array([42., 84.]), np.array([0.7, 0.2]))
    iters, mean, low, high = band([a, b])
    assert iters.tolist() == [42, 84]
    assert np.allclose(mean, [0.6, 0.3])
    assert low.tolist() == [0.5, 0.2] and high.tolist() == [0.7, 0.4]


def test_plot_and_the_tool(tmp_path):
    runs = []
    for seed, offset in enumerate((0.0, 0.1)):
        runs.append(
            write_run(
                tmp_path / f's{seed}', {
                    'a': [
                        val(1, 0.5 + offset, train_iter=42),
                        val(2, 0.4 + offset, train_iter=84)
                    ]
                }))
    path = plot_curves(
        {'x': [curve(read_val_records(r), 'depth/abs_rel') for r in runs]},
        str(tmp_path / 'c.png'), 'Abs Rel')
    assert Path(path).stat().st_size > 1000
    assert not list(tmp_path.glob('*.tmp*'))
    out = subprocess.run([
        sys.executable,
        str(ROOT / 'tools' / 'plot_curves.py'), '--run', 'BEV', *runs, '--key',
        'depth/abs_rel', '--out',
        str(tmp_path / 'curves.png')
    ],
                         capture_output=True,
                         text=True,
                         check=True).stdout
    assert '| 42 | 0.550 [0.500, 0.600] |' in out
    assert '| 84 | 0.450 [0.400, 0.500] |' in out
    assert (tmp_path / 'curves_depth_abs_rel.png').is_file()
    bad = subprocess.run([
        sys.executable,
        str(ROOT / 'tools' / 'plot_curves.py'), '--run', 'BEV', runs[0],
        '--key', 'nope', '--out',
        str(tmp_path / 'x.png')
    ],
                         capture_output=True,
                         text=True)
    assert bad.returncode != 0 and 'nope' in bad.stderr


def test_validations_within_an_epoch_are_kept_apart(tmp_path):
    """StepValTrainLoop validates several times an epoch: the same ``step``
    (the epoch), other ``train_iter``; a resumed run's repeat of one
    replaces it."""
    run = write_run(
        tmp_path, {
            'a': [
                val(0, 0.6, train_iter=10),
                val(0, 0.5, train_iter=20),
                val(1, 0.9, train_iter=50)
            ],
            'b': [val(1, 0.45, train_iter=50),
                  val(1, 0.4, train_iter=60)]
        })
    iters, values = curve(read_val_records(run), 'depth/abs_rel')
    assert iters.tolist() == [10, 20, 50, 60]
    assert values.tolist() == [0.6, 0.5, 0.45, 0.4]
