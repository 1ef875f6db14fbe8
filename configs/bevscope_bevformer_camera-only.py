# Ablation: camera-only fusion (no BEV encoder, no BEV tokens in ScopeHead),
# the SurroundDepth-like baseline at otherwise identical settings and on the
# same samples and frames (the history frame is loaded and unused).
_base_ = ['./bevscope_bevformer.py']

model = dict(bev_encoder=None, img_neck=None)
