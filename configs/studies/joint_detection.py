# Joint depth and 3D detection on the synthetic world (issue 12): the same
# BEVFormer model trained for depth alone, for detection alone (depth
# losses off) and for both, at the study budget; one evaluation gives the
# depth tables and NuScenesMetric's mAP and NDS.
#   python tools/study.py configs/studies/joint_detection.py
_base_ = ['./_base_/synthetic.py']

title = 'Joint depth and detection (BEVFormer + CenterHead)'
runs = [
    dict(name='depth only', config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='detection only',
        config='configs/bevscope_bevformer_det-only_synthetic.py'),
    dict(name='joint', config='configs/bevscope_bevformer_det_synthetic.py'),
]
claims = [
    dict(
        claim='joint training helps depth',
        better='joint',
        worse='depth only',
        subset='',
        metric='abs_rel'),
    dict(
        claim='joint training helps detection (mAP)',
        better='joint',
        worse='detection only',
        subset='detection',
        metric='mAP'),
    dict(
        claim='joint training helps detection (NDS)',
        better='joint',
        worse='detection only',
        subset='detection',
        metric='NDS'),
]
