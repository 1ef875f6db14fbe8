"""The loss benchmark: SSIM variants, their precision, workers, rows."""
import torch

from projects.bevscope.benchmarks import (LOSSES, build_loss, loss_header,
                                          loss_row, loss_worker_options,
                                          make_inputs, measure_losses,
                                          run_loss_worker, ssim_errors,
                                          ssim_variants)
from projects.bevscope.models import losses


def test_loss_benchmark_precision_column():
    errors = ssim_errors()
    assert set(errors) == set(ssim_variants())
    assert errors['bevscope'] < 1e-6
    if 'kernel' in errors:  # the CPU kernel could be built
        assert errors['kernel'] < 1e-6
        loss = build_loss('plain', 'kernel')
        x = torch.rand(1, 1, 3, 5, 6)
        assert loss.uses_kernel(x, x[:, 0])
        assert not build_loss('plain', 'bevscope').uses_kernel(x, x[:, 0])
    # raw moments cancel in float32 on the flat images
    assert errors['one-pass'] > 1e-5 and errors['five-pass'] > 1e-5


def test_each_variant_swaps_its_ssim_in():
    variants = ssim_variants()
    for name in ('bevscope', 'one-pass', 'five-pass'):
        loss = build_loss('adaptive', name)
        assert isinstance(loss, losses.AdaptivePhotometricLoss)
        assert type(loss.ssim) is variants[name]
    assert type(build_loss('plain', 'bevscope')) is losses.PhotometricLoss


def test_inputs_of_one_sample():
    inputs = make_inputs(cameras=2, sources=3, scales=4, h=8, w=10)
    assert inputs['target'].shape == (2, 3, 8, 10)
    assert inputs['identity'].shape == (2, 3, 3, 8, 10)
    assert len(inputs['warped']) == len(inputs['valid']) == 4
    assert all(x.requires_grad and x.shape == (2, 3, 3, 8, 10)
               for x in inputs['warped'])
    assert inputs['valid'][0].shape == (2, 3, 1, 8, 10)
    # seeded: the same inputs in every worker
    again = make_inputs(cameras=2, sources=3, scales=4, h=8, w=10)
    assert torch.equal(inputs['warped'][3], again['warped'][3])


def test_timing_worker_reports_every_variant():
    times = measure_losses(
        '16x24', 'plain', 'time', cameras=1, sources=1, scales=1, repeats=2)
    assert times['threads'] == torch.get_num_threads()
    for name in ssim_variants():
        for step in ('fwd', 'fwd+bwd'):
            best, median = times[f'{name} {step}']
            assert 0 < best <= median
    # bevscope's own per-round ratios are exactly 1
    assert times['ratios']['bevscope'] == 1.0
    peak = measure_losses('16x24', 'plain', 'one-pass', cameras=1, scales=1)
    assert set(peak) == {'peak_mib'} and peak['peak_mib'] >= 0


def test_worker_options_pass_only_what_is_set():
    assert loss_worker_options(
        cameras=6, sources=2, scales=0, repeats=5,
        threads=None) == ['--cameras=6', '--sources=2', '--repeats=5']


def test_loss_worker_runs_with_the_mmap_threshold(tmp_path):
    script = tmp_path / 'echo.py'
    script.write_text('import json, os, sys\n'
                      'print("log line")\n'
                      'print(json.dumps(dict(argv=sys.argv[1:], '
                      'mmap=os.environ["MALLOC_MMAP_THRESHOLD_"])))\n')
    out = run_loss_worker(
        str(script), ['96x160', 'plain', 'time'], ['--cameras=2'])
    assert out == dict(
        argv=['--worker', '96x160', 'plain', 'time', '--cameras=2'],
        mmap='65536')


def test_table_lines():
    assert LOSSES == ('plain', 'adaptive')
    assert loss_header(6, 2, 4, 5).splitlines() == [
        '6 cameras, 2 sources, 4 scales; ms: best / median of 5; peak = '
        'ru_maxrss growth over one forward+backward, fresh process per '
        'number; err = max |SSIM - float64 reference| in float32',
        '     size      loss       ssim thr          fwd ms      fwd+bwd ms'
        '  peak MiB x time      err'
    ]
    times = {
        'threads': 2,
        'ratios': {
            'one-pass': 1.5834
        },
        'one-pass fwd': [30.6, 31.4],
        'one-pass fwd+bwd': [56.0, 59.6]
    }
    assert loss_row('96x160', 'adaptive', 'one-pass', times, 6.4,
                    5.8e-4) == ('   96x160  adaptive   one-pass   2'
                                '         31 / 31         56 / 60'
                                '         6   1.58  5.8e-04')
