# Ablation: without the depth consistency loss (MCDP).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(depth_cons_loss=None)
