# Paper Table 1 at the long budget (25 epochs, 1050 steps on the default
# world), where the recipe has converged (docs/model.md "Longer budgets"):
# camera-only fusion against BEVScope with BEVFormer, as it is and reading
# the BEV along each camera ray. Three seeds, paired initial weights,
# learning curves every 210 steps. BEV reliance of each BEV checkpoint:
#   python tools/bev_reliance.py CONFIG work_dirs/studies/table1_long/...
#   python tools/study.py configs/studies/table1_long.py
_base_ = ['./_base_/synthetic_long.py']

title = 'Table 1 at the long budget: camera-only fusion and BEVFormer'
runs = [
    dict(
        name='camera-only',
        config='configs/bevscope_camera-only_synthetic_long.py'),
    dict(
        name='BEVFormer',
        config='configs/bevscope_bevformer_synthetic_long.py'),
    dict(
        name='BEVFormer + rays',
        config='configs/bevscope_bevformer_synthetic_bev-rays_long.py'),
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
        claim='BEV read along the rays beats camera-view fusion',
        better='BEVFormer + rays',
        worse='camera-only',
        subset='',
        metric='abs_rel'),
    dict(
        claim='Reading the BEV along the rays helps BEVFormer',
        better='BEVFormer + rays',
        worse='BEVFormer',
        subset='',
        metric='abs_rel'),
]
