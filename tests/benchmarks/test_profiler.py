"""The profiler table of the benchmarks."""
import torch

from projects.bevscope.benchmarks import top_operators


def test_profile_table_lists_the_top_operators():
    a = torch.rand(64, 64)
    table = top_operators(lambda: (a @ a).exp().sum(), 'cpu', 2)
    rows = [ln for ln in table.splitlines() if ln.strip().startswith('aten::')]
    assert len(rows) == 2
    assert any('aten::mm' in r or 'aten::exp' in r for r in rows)
