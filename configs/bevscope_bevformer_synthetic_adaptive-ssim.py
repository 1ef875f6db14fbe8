# Ablation (paper Table 3): the adaptive loss as the paper's prose reads it,
# weight S (attend less to pixels that changed a lot) instead of Eq. 7's
# 1 - S.
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(photometric_loss=dict(weight='ssim'))
