"""The benchmark tools' profiler table and SSIM precision check."""
import torch

import tiny


def test_profile_table_lists_the_top_operators():
    benchmark = tiny.load_tool('benchmark')
    a = torch.rand(64, 64)
    table = benchmark.top_operators(lambda: (a @ a).exp().sum(), 'cpu', 2)
    rows = [ln for ln in table.splitlines() if ln.strip().startswith('aten::')]
    assert len(rows) == 2
    assert any('aten::mm' in r or 'aten::exp' in r for r in rows)


def test_loss_benchmark_precision_column():
    losses = tiny.load_tool('benchmark_losses')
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


def test_amp_pair_is_timed_interleaved_and_reported():
    benchmark = tiny.load_tool('benchmark')
    calls = []
    a, b = benchmark.timed_pair(lambda: calls.append('a'),
                                lambda: calls.append('b'), 3, 'cpu')
    # one warm-up each, then rounds a b / b a / a b
    assert calls == ['a', 'b', 'a', 'b', 'b', 'a', 'a', 'b']
    assert a >= 0 and b >= 0
    common = dict(
        size='96x160',
        cameras=6,
        clock='wall',
        params=1.0,
        infer=0.5,
        amp='bf16: native bf16 (avx512_bf16)')
    results = [
        dict(
            common,
            name='camera-only',
            variant='camera-only',
            train=2.0,
            train_amp=1.0),
        dict(
            common,
            name='bevformer_synthetic',
            variant='bev',
            train=3.0,
            train_amp=2.0)
    ]
    text = benchmark.report(results, 'cpu')
    assert 'interleaved rounds (bf16: native bf16 (avx512_bf16))' in text
    assert 'camera-only train x2.00 faster' in text
    assert 'bevformer_synthetic train x1.50 faster' in text


def test_amp_worker_times_both_steps(tmp_path):
    """One worker with ``--amp`` on the synthetic BEVFormer config shrunk
    to the tiny sizes: both steps run and are reported, with the CPU's
    bf16 support named."""
    import tiny
    config = tmp_path / 'tiny_bevformer.py'
    config.write_text(
        f"_base_ = ['{tiny.CONFIGS / 'bevscope_bevformer_synthetic.py'}']\n"
        f'model = {tiny.synthetic_overrides()!r}\n')
    benchmark = tiny.load_tool('benchmark')
    args = benchmark.parse_args([
        '--config',
        str(config), '--iters', '1', '--threads', '1', '--amp', '--device',
        'cpu', '--worker', '64x96', 'bev'
    ])
    result = benchmark.worker(args)
    assert result['train'] > 0 and result['train_amp'] > 0
    assert result['amp'].startswith('bf16: ')


def test_det_cost_counts_the_candidates_that_reach_nms():
    """Cells whose heatmap score passes the threshold, within the top-k
    of each task, summed over the tasks."""
    from types import SimpleNamespace
    det_cost = tiny.load_tool('det_cost')
    logit = torch.logit(torch.tensor(0.3)).item()
    low = torch.logit(torch.tensor(0.05)).item()

    def heatmap(n_high):
        hm = torch.full((1, 2, 4, 5), low)
        hm.view(-1)[:n_high] = logit
        return [dict(heatmap=hm)]

    outs = (heatmap(3), heatmap(9))  # the second task: 9 pass, top-6 kept

    def det_head(feats):
        return outs

    det_head.bbox_coder = SimpleNamespace(max_num=6, score_threshold=0.1)

    class Model:

        def data_preprocessor(self, batch, training):
            return dict(inputs={}, data_samples=[])

        def __call__(self, inputs, samples, mode):
            assert mode == 'tensor'
            return dict(bev=torch.zeros(1))

        def det_feats(self, bev):
            return [bev]

    model = Model()
    model.det_head = det_head
    assert det_cost.candidates(model, None) == 3 + 6
