"""``projects.bevscope.studies.report`` on hand-made run JSONs: detection
metrics get their own table and can be claimed on."""
import re
import statistics
from pathlib import Path

import pytest

from projects.bevscope.studies import load_study, write_report
from projects.bevscope.studies.spec import dump_json, run_settings
from study_configs import tables

ROOT = Path(__file__).resolve().parents[2]
CELL = re.compile(r'^(-?[\d.]+) ± ([\d.]+) \[(-?[\d.]+), (-?[\d.]+)\]$')


def test_detection_metrics_are_tabulated(tmp_path):
    """NuScenesMetric's mAP and NDS get a table of their own (mean, std,
    range over the seeds) and can be claimed on; per-class APs do not."""
    study_file = tmp_path / 'det.py'
    study_file.write_text(f"""
title = 'Detection'
seeds = [0, 1, 2]
runs = [
    dict(name='joint', config={str(ROOT / 'configs' /
                                   'bevscope_bevformer_det_synthetic.py')!r}),
    dict(name='det only', config={str(
        ROOT / 'configs' / 'bevscope_bevformer_det-only_synthetic.py')!r}),
]
claims = [
    dict(claim='joint helps', better='joint', worse='det only',
         subset='detection', metric='NDS'),
]
""")
    study = load_study(str(study_file), str(tmp_path / 'out'))
    det = 'NuScenes metric/pred_instances_3d_NuScenes/'
    values = {
        'joint': ([0.10, 0.14, 0.12], [0.30, 0.34, 0.35]),
        'det only': ([0.05, 0.09, 0.02], [0.20, 0.25, 0.22]),
    }
    for spec in study['specs']:
        mAP, nds = (v[spec['seed']] for v in values[spec['run']])
        dump_json(
            dict(
                run_settings(spec),
                study=spec['study'],
                run=spec['run'],
                seed=spec['seed'],
                iters=2,
                threads=1,
                train_seconds=1.0,
                test_seconds=1.0,
                cam_names=['CAM_FRONT'],
                metrics={
                    'depth/abs_rel': 0.2,
                    'depth/CAM_FRONT/abs_rel': 0.3,
                    det + 'mAP': mAP,
                    det + 'NDS': nds,
                    det + 'car_AP_dist_1.0': 0.9,
                }), spec['result'])
    path = write_report(study)
    assert path == str(tmp_path / 'out' / 'det.md')
    parsed = tables((tmp_path / 'out' / 'det.md').read_text())
    table = parsed['Detection (NuScenesMetric, all classes)']
    for run, (mAP, nds) in values.items():
        for name, seeds in (('mAP ↑', mAP), ('NDS ↑', nds)):
            mean, std, low, high = map(float,
                                       CELL.match(table[run][name]).groups())
            assert mean == pytest.approx(statistics.mean(seeds), abs=6e-4)
            assert std == pytest.approx(statistics.stdev(seeds), abs=6e-4)
            assert (low, high) == (min(seeds), max(seeds))
        assert list(table[run]) == ['seeds', 'mAP ↑', 'NDS ↑']
    assert parsed['Claims']['joint helps']['verdict'] == 'held'
    assert 'car_AP' not in (tmp_path / 'out' / 'det.md').read_text()
