# Table 3's control at the long budget: the synthetic BEVFormer recipe of
# configs/bevscope_bevformer_synthetic_long.py with the plain photometric
# loss (no adaptive weight), as bevscope_bevformer_synthetic_no-adaptive.py
# is for the demo budget (configs/studies/table3_long.py).
_base_ = ['./bevscope_bevformer_synthetic_long.py']

model = dict(
    photometric_loss=dict(_delete_=True, type='PhotometricLoss', alpha=0.85))
