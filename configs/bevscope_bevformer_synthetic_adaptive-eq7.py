# Ablation (paper Table 3): the adaptive loss as Eq. 7 reads literally,
# weight 1 - S (attend more to pixels that changed a lot), instead of the
# default S (the paper's stated aim: attend less to them).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(photometric_loss=dict(weight='one_minus_ssim'))
