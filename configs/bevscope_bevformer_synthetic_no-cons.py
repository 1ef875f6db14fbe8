# Ablation (paper Table 4): without both consistency losses, pose (Eq. 8)
# and depth (MCDP).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(pose_loss=None, depth_cons_loss=None)
