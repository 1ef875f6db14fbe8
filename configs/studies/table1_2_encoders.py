# Paper Tables 1 and 2 on the synthetic world: camera-only fusion (the
# SurroundDepth-like baseline) against BEVScope with each BEV encoder.
#   python tools/study.py configs/studies/table1_2_encoders.py
_base_ = ['./_base_/synthetic.py']

title = 'Tables 1 and 2: camera-only fusion and the BEV encoders'
runs = [
    dict(
        name='camera-only',
        config='configs/bevscope_camera-only_synthetic.py'),
    dict(name='BEVFormer', config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='BEVFormer-tiny',
        config='configs/bevscope_bevformer-tiny_synthetic.py'),
    dict(name='BEVDet', config='configs/bevscope_bevdet_synthetic.py'),
    dict(name='BEVDet4D', config='configs/bevscope_bevdet4d_synthetic.py'),
]
claims = [
    dict(
        claim='BEV features beat camera-view fusion (Table 1)',
        better='BEVFormer',
        worse='camera-only',
        subset='',
        metric='abs_rel'),
    dict(
        claim='BEV features beat camera-view fusion, metric scale',
        better='BEVFormer',
        worse='camera-only',
        subset='',
        metric='abs_rel',
        protocol='scale_aware'),
    dict(
        claim='BEVFormer beats BEVDet (Table 2)',
        better='BEVFormer',
        worse='BEVDet',
        subset='',
        metric='abs_rel'),
    dict(
        claim='BEVFormer beats BEVDet4D (Table 2)',
        better='BEVFormer',
        worse='BEVDet4D',
        subset='',
        metric='abs_rel'),
    dict(
        claim='BEVDet4D beats BEVDet (Table 2)',
        better='BEVDet4D',
        worse='BEVDet',
        subset='',
        metric='abs_rel'),
]
