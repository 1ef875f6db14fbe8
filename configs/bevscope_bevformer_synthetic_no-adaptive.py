# Ablation (paper Table 3): the plain photometric loss (Eq. 5-6, with
# automasking) instead of the adaptive one (Eq. 7).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(
    photometric_loss=dict(_delete_=True, type='PhotometricLoss', alpha=0.85))
