# Ablation (paper Table 4): without the camera-pose consistency loss (Eq. 8).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(pose_loss=None)
