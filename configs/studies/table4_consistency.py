# Paper Table 4 on the synthetic world: with and without the camera-pose
# consistency loss (Eq. 8) and the depth consistency loss (MCDP).
#   python tools/study.py configs/studies/table4_consistency.py
_base_ = ['./_base_/synthetic.py']

title = 'Table 4: pose and depth consistency'
runs = [
    dict(name='both', config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='no pose consistency',
        config='configs/bevscope_bevformer_synthetic_no-pose-cons.py'),
    dict(
        name='no depth consistency',
        config='configs/bevscope_bevformer_synthetic_no-depth-cons.py'),
    dict(
        name='neither',
        config='configs/bevscope_bevformer_synthetic_no-cons.py'),
]
claims = [
    dict(
        claim='camera-pose consistency helps (Table 4)',
        better='both',
        worse='no pose consistency',
        subset='',
        metric='abs_rel'),
    dict(
        claim='depth consistency helps',
        better='both',
        worse='no depth consistency',
        subset='',
        metric='abs_rel'),
    dict(
        claim='the consistency losses together help',
        better='both',
        worse='neither',
        subset='',
        metric='abs_rel'),
]
