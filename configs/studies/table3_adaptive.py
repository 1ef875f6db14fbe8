# Paper Table 3 on the synthetic world: the plain photometric loss against
# the adaptive one in both readings (Eq. 7's 1 - SSIM, the prose's SSIM,
# the default), on all samples and on the dynamic subset.
#   python tools/study.py configs/studies/table3_adaptive.py
_base_ = ['./_base_/synthetic.py']

title = 'Table 3: the adaptive photometric loss'
runs = [
    dict(
        name='plain photometric',
        config='configs/bevscope_bevformer_synthetic_no-adaptive.py'),
    dict(
        name='adaptive, 1 - SSIM (Eq. 7)',
        config='configs/bevscope_bevformer_synthetic_adaptive-eq7.py'),
    dict(
        name='adaptive, SSIM',
        config='configs/bevscope_bevformer_synthetic.py'),
]
claims = [
    dict(
        claim='the adaptive loss helps on dynamic scenes (Table 3)',
        better='adaptive, 1 - SSIM (Eq. 7)',
        worse='plain photometric',
        subset='dynamic',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss helps on moving objects (Fig. 7)',
        better='adaptive, 1 - SSIM (Eq. 7)',
        worse='plain photometric',
        subset='moving_objects',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss helps on all samples (Table 1)',
        better='adaptive, 1 - SSIM (Eq. 7)',
        worse='plain photometric',
        subset='',
        metric='abs_rel'),
    # the prose's reading of S (attend less to changing pixels)
    dict(
        claim='the adaptive loss, read as S, helps on dynamic scenes',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='dynamic',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss, read as S, helps on moving objects',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='moving_objects',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss, read as S, helps on all samples',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='',
        metric='abs_rel'),
]
