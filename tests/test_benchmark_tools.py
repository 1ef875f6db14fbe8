"""The benchmark tools' profiler table and SSIM precision check."""
import importlib.util
from pathlib import Path

import torch

TOOLS = Path(__file__).resolve().parents[1] / 'tools'


def load_tool(name):
    """Import tools/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(name, TOOLS / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_profile_table_lists_the_top_operators():
    benchmark = load_tool('benchmark')
    a = torch.rand(64, 64)
    table = benchmark.top_operators(lambda: (a @ a).exp().sum(), 'cpu', 2)
    rows = [ln for ln in table.splitlines() if ln.strip().startswith('aten::')]
    assert len(rows) == 2
    assert any('aten::mm' in r or 'aten::exp' in r for r in rows)


def test_loss_benchmark_precision_column():
    losses = load_tool('benchmark_losses')
    errors = losses.ssim_errors()
    assert errors['bevscope'] < 1e-6
    if 'kernel' in errors:  # the CPU kernel could be built
        assert errors['kernel'] < 1e-6
        loss = losses.build('plain', 'kernel')
        x = torch.rand(1, 1, 3, 5, 6)
        assert loss.uses_kernel(x, x[:, 0])
        assert not losses.build('plain', 'bevscope').uses_kernel(x, x[:, 0])
    # raw moments cancel in float32 on the flat images
    assert errors['one-pass'] > 1e-5 and errors['five-pass'] > 1e-5
