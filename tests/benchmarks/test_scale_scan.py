"""The scale scan's tables, sample choice and pose errors."""
import math

import torch

from projects.bevscope.benchmarks import pose_errors, scan_indices
from projects.bevscope.benchmarks.scale_scan import table


def test_table_of_one_mode():
    rows = {
        0.5: dict(loss_b=0.25, loss_a=0.5),
        1.0: dict(loss_a=0.25, loss_b=0.25),
        2.0: dict(loss_a=1.0)
    }
    assert table('min', [0.5, 1.0, 2.0], rows).splitlines() == [
        "spatial_mode='min'",
        '| k | loss_a | loss_b | total | total / total(1) |',
        '|---|---|---|---|---|',
        '| 0.5 | 0.5 | 0.25 | 0.75 | 1.500 |',
        '| 1 | 0.25 | 0.25 | 0.5 | 1.000 |',
        '| 2 | 1 | 0 | 1 | 2.000 |',
    ]
    # no k = 1: no ratio
    assert table('separate', [2.0], {
        2.0: dict(loss_a=1.0)
    }).endswith('| 2 | 1 | 1 | - |')


def test_samples_spread_over_the_dataset():
    assert scan_indices(10, 4).tolist() == [0, 3, 6, 9]
    assert scan_indices(3, 8).tolist() == [0, 1, 2]
    assert scan_indices(5, 1).tolist() == [0]


def motion(yaw_deg: float, t) -> torch.Tensor:
    """``T_src_from_tgt`` (1, 1, 4, 4): a yaw and a translation."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    m = torch.eye(4)
    m[:2, :2] = torch.tensor([[c, -s], [s, c]])
    m[:3, 3] = torch.tensor(t)
    return m[None, None]


def test_pose_errors_of_known_motions():
    true = {1: motion(0, [2.0, 0, 0]), 2: motion(10, [0, 1.0, 0])}
    same = pose_errors(true, true)
    assert same['translation error (m)'] == 0
    assert same['rotation error (deg)'] < 1e-2  # float32 acos near 1
    assert same['|t| predicted / true'] == 1
    # frame 1 twice as far, frame 2 turned 30 degrees more
    pred = {1: motion(0, [4.0, 0, 0]), 2: motion(40, [0, 1.0, 0])}
    errors = pose_errors(pred, true)
    assert math.isclose(errors['translation error (m)'], 1.0)
    assert math.isclose(errors['rotation error (deg)'], 15.0, rel_tol=1e-4)
    assert math.isclose(errors['|t| predicted / true'], 1.5)
