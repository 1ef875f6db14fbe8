# Focal-normalised depth (paper Sec. IV, after Lee et al.) on and off.
#   python tools/study.py configs/studies/focal_scale.py
_base_ = ['./_base_/synthetic.py']

title = 'Focal-normalised depth'
runs = [
    dict(
        name='focal-normalised',
        config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='metric depth',
        config='configs/bevscope_bevformer_synthetic_no-focal-scale.py'),
]
claims = [
    dict(
        claim='focal normalisation helps (Sec. IV)',
        better='focal-normalised',
        worse='metric depth',
        subset='',
        metric='abs_rel'),
    dict(
        claim='focal normalisation helps, metric scale',
        better='focal-normalised',
        worse='metric depth',
        subset='',
        metric='abs_rel',
        protocol='scale_aware'),
]
