"""bf16 autocast on the CPU (``tools/train.py --amp``, issue 26).

The networks run in bfloat16 under ``CPUBF16OptimWrapper.optim_context``;
the losses stay float32 with autocast off. Checked: autocast reaches the
networks (their outputs are bf16), ``BEVScope.depth_losses`` under
autocast is bit-identical to the same call without it (any op of the
losses that autocast lowered to bf16 would move the value by ~2^-8
relative), parameters and gradients stay float32, and the CPU's support is
read from ``/proc/cpuinfo`` flags.
"""
import pytest
import torch
from mmengine.optim import build_optim_wrapper
from test_bevscope import CAMS, make_batch, tiny_model_cfg

from projects.bevscope.engine import CPUBF16OptimWrapper, cpu_bf16_support
from projects.bevscope.models.geometry import pose_vec_to_mat
from tiny import build

CPUINFO = '''processor\t: 0
vendor_id\t: AuthenticAMD
flags\t\t: fpu sse2 avx2 avx512f avx512bw {extra}
bugs\t\t: sysret_ss_attrs

processor\t: 1
flags\t\t: fpu sse2 avx2 avx512f avx512bw {extra}
'''


@pytest.mark.parametrize('extra, native', [('avx512_bf16', True),
                                           ('amx_bf16 amx_tile', True),
                                           ('avx512vl', False), ('', False)])
def test_cpu_support_is_read_from_the_flags(extra, native):
    found, reason = cpu_bf16_support(CPUINFO.format(extra=extra))
    assert found is native
    assert '\n' not in reason
    if native:
        assert reason.startswith('native bf16 (')
    else:
        assert 'emulated' in reason and 'avx512_bf16' in reason


def test_cpu_support_without_flags_line():
    assert cpu_bf16_support('processor : 0\n')[0] is False


def test_pose_matrix_is_float32_from_bf16_vectors():
    axisangle = torch.tensor([[0.01, -0.02, 0.03]])
    translation = torch.tensor([[0.5, 0.1, -0.2]])
    ref = pose_vec_to_mat(axisangle.double(), translation.double())
    with torch.autocast('cpu', dtype=torch.bfloat16):
        mat = pose_vec_to_mat(axisangle.bfloat16(), translation.bfloat16())
    assert mat.dtype == torch.float32
    # the only error is the inputs' rounding to bf16 (2^-9 relative each)
    assert torch.allclose(mat.double(), ref, atol=0.5 * 2**-8)


def record_dtypes(model):
    """Output dtypes of the backbone's first conv and the depth decoder, and
    the input dtypes of the photometric loss, as the step runs."""
    seen = {}

    def out_hook(name):

        def hook(module, args, out):
            seen.setdefault(name, out.dtype)

        return hook

    def loss_hook(module, args):
        seen.setdefault('photometric',
                        {a.dtype
                         for a in args if isinstance(a, torch.Tensor)})

    model.backbone.conv1.register_forward_hook(out_hook('conv1'))
    model.pose_net.encoder.conv1.register_forward_hook(out_hook('pose'))
    model.photometric_loss.register_forward_pre_hook(loss_hook)
    return seen


def test_networks_run_in_bf16_and_losses_in_float32():
    model = build(tiny_model_cfg(CAMS[:3]))
    model.train()
    inputs, samples = make_batch()
    seen = record_dtypes(model)
    wrapper = build_optim_wrapper(
        model,
        dict(type='CPUBF16OptimWrapper', optimizer=dict(type='Adam', lr=1e-3)))
    assert isinstance(wrapper, CPUBF16OptimWrapper)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with wrapper.optim_context(model):
        losses = model.loss(inputs, samples)
    assert seen['conv1'] == torch.bfloat16
    assert seen['pose'] == torch.bfloat16
    assert seen['photometric'] == {torch.float32}
    assert all(v.dtype == torch.float32 for v in losses.values())
    wrapper.update_params(sum(losses.values()))
    params = list(model.parameters())
    assert all(p.dtype == torch.float32 for p in params)
    assert all(p.grad is None or p.grad.dtype == torch.float32 for p in params)
    moved = [
        k for k, v in model.state_dict().items()
        if v.is_floating_point() and not torch.equal(v, before[k])
    ]
    assert any(k.startswith('depth_head.') for k in moved)
    assert any(k.startswith('pose_net.') for k in moved)


def test_depth_losses_ignore_autocast():
    """Same disparities and motions: the same float32 losses, to the bit,
    with and without bf16 autocast around the call."""
    model = build(tiny_model_cfg(CAMS[:3]))
    model.train()
    inputs, samples = make_batch()
    frame_ids = samples[0].frame_ids
    with torch.no_grad():
        disps = model(inputs, samples, mode='tensor')['disp']
        motions = {
            t: model.ego_motion(inputs, t)
            for t in range(1, len(frame_ids))
        }
    plain = model.depth_losses(inputs, frame_ids, disps, motions)
    with torch.autocast('cpu', dtype=torch.bfloat16):
        cast = model.depth_losses(inputs, frame_ids, disps, motions)
        # bf16 disparities (a network's output) are promoted, not rounded
        # further: equal to float32 ones holding the same values
        rounded = [d.bfloat16() for d in disps]
        from_bf16 = model.depth_losses(inputs, frame_ids, rounded, motions)
    ref = model.depth_losses(inputs, frame_ids, [d.float() for d in rounded],
                             motions)
    assert plain.keys() == cast.keys()
    for key in plain:
        assert cast[key].dtype == torch.float32
        assert torch.equal(cast[key], plain[key]), key
        assert torch.equal(from_bf16[key], ref[key]), key


def test_the_wrapper_warns_where_bf16_would_be_emulated(monkeypatch, capsys):
    """Named directly (a study's ``optim_wrapper.type``), the bf16 wrapper
    says in one line when this CPU lacks native bf16, and is silent where
    it has it."""
    from mmengine.logging import MMLogger

    import projects.bevscope.engine.optim_wrapper as module
    model = torch.nn.Linear(2, 2)
    cfg = dict(type='CPUBF16OptimWrapper', optimizer=dict(type='SGD', lr=1))
    MMLogger.get_instance('bf16_warning', log_level='INFO')
    for native, flags in ((False, 'fpu avx2'), (True, 'fpu avx512_bf16')):
        monkeypatch.setattr(
            module,
            'cpu_bf16_support',
            lambda flags=flags: cpu_bf16_support(f'flags\t: {flags}\n'))
        capsys.readouterr()
        build_optim_wrapper(model, cfg)
        lines = [
            line for line in capsys.readouterr().out.splitlines()
            if 'CPUBF16OptimWrapper' in line
        ]
        if native:
            assert lines == []
        else:
            assert len(lines) == 1, lines
            assert ('no native bf16 on this CPU (none of avx512_bf16, '
                    'amx_bf16 in /proc/cpuinfo)') in lines[0]
            assert 'tools/train.py --amp' in lines[0]
