# The BEVFormer recipe with ScopeHead reading the BEV along each feature
# pixel's camera ray (configs/bevscope_bevformer_synthetic_bev-rays.py) at the
# long budget (configs/bevscope_bevformer_synthetic_long.py).
#   python tools/train.py configs/bevscope_bevformer_synthetic_bev-rays_long.py
_base_ = ['./bevscope_bevformer_synthetic_long.py']

model = dict(depth_head=dict(ray_samples=8, ray_range=(1.0, 60.0)))
