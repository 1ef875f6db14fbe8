# bf16 autocast on the CPU (`tools/train.py --amp`, issue 26) against
# float32: the same recipe, seeds and initial weights (paired), at the demo
# budget. The bf16 run needs a CPU with native bf16 (avx512_bf16 or
# amx_bf16; `projects.bevscope.engine.cpu_bf16_support()`); elsewhere
# PyTorch emulates bf16, which is slow but gives the same numbers.
#   python tools/study.py configs/studies/amp_bf16.py
_base_ = ['./_base_/synthetic.py']

title = 'bf16 autocast against float32 (paired)'
runs = [
    dict(name='float32', config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='bf16 autocast',
        config='configs/bevscope_bevformer_synthetic.py',
        cfg_options={'optim_wrapper.type': 'CPUBF16OptimWrapper'}),
]
claims = [
    dict(
        claim='bf16 autocast costs no accuracy',
        better='float32',
        worse='bf16 autocast',
        subset='',
        metric='abs_rel'),
    dict(
        claim='bf16 autocast costs no accuracy, metric scale',
        better='float32',
        worse='bf16 autocast',
        subset='',
        metric='abs_rel',
        protocol='scale_aware'),
]
