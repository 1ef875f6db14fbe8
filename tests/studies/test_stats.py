"""``projects.bevscope.studies.stats``: metric keys, the claims' verdicts
on hand-made seed values (independent min-max ranges and per-seed
differences)."""
import pytest

from projects.bevscope.studies import (format_diffs, judge, judge_paired,
                                       paired, parse_key, summarize)


@pytest.mark.parametrize(
    'key, parsed',
    [
        ('depth/abs_rel', ('', 'median', 'abs_rel')),
        ('depth/scale_aware/dynamic/abs_rel',
         ('dynamic', 'scale_aware', 'abs_rel')),
        ('depth/dense/moving_objects/a1',
         ('dense/moving_objects', 'median', 'a1')),
        ('depth/CAM_FRONT/abs_rel', None),  # a camera's row
        ('depth/scale_aware/CAM_FRONT/rmse', None),
        ('depth/dynamic/count', None),  # not a tabulated metric
        ('loss', None),
        ('NuScenes metric/pred_instances_3d_NuScenes/NDS',
         ('detection', 'median', 'NDS')),
        ('NuScenes metric/pred_instances_3d_NuScenes/car_AP_dist_1.0', None),
    ])
def test_metric_keys(key, parsed):
    assert parse_key(key, ['CAM_FRONT', 'CAM_BACK']) == parsed


@pytest.mark.parametrize(
    'better, worse, metric, verdict',
    [
        ((0.20, 0.22), (0.25, 0.30), 'abs_rel', 'held'),
        ((0.25, 0.30), (0.20, 0.22), 'abs_rel', 'not held'),
        ((0.20, 0.26), (0.25, 0.30), 'abs_rel', 'within the spread'),
        ((0.70, 0.75), (0.60, 0.65), 'a1', 'held'),  # higher is better
        ((0.60, 0.65), (0.70, 0.75), 'a1', 'not held'),
        ((0.20, ), (0.30, ), 'abs_rel', 'not measured (fewer than 2 seeds)'),
    ])
def test_claim_verdicts(better, worse, metric, verdict):
    summary = [summarize(list(v)) for v in (better, worse)]
    assert judge(*summary, metric) == verdict


@pytest.mark.parametrize(
    'diffs, metric, verdict',
    [
        ((0.01, 0.002, 0.03), 'abs_rel', 'held (paired)'),
        ((-0.01, -0.002), 'abs_rel', 'not held (paired)'),
        ((0.01, -0.002, 0.03), 'abs_rel', 'mixed (paired)'),
        ((0.01, 0.0), 'abs_rel', 'mixed (paired)'),  # a tie is no win
        ((-0.02, -0.01), 'a1', 'held (paired)'),  # higher is better
        ((0.02, 0.01), 'a1', 'not held (paired)'),
        ((0.05, ), 'abs_rel', 'not measured (fewer than 2 paired seeds)'),
    ])
def test_paired_verdicts(diffs, metric, verdict):
    assert judge_paired(list(diffs), metric) == verdict


def test_paired_differences_match_seeds():
    """Only seeds both runs finished are paired, seed with seed; the
    ranges of the two runs overlap (within the spread) while every seed's
    difference has the claimed sign (held, paired)."""
    better = {0: 0.20, 1: 0.30, 2: 0.25, 3: 0.10}
    worse = {0: 0.22, 1: 0.31, 2: 0.27}
    diffs = paired(better, worse)
    assert diffs == pytest.approx([0.02, 0.01, 0.02])
    assert format_diffs(diffs) == '+0.017 [+0.010, +0.020]'
    summary = [summarize(list(v.values())) for v in (better, worse)]
    assert judge(*summary, 'abs_rel') == 'within the spread'
    assert judge_paired(diffs, 'abs_rel') == 'held (paired)'
