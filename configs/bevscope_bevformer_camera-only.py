# Ablation: camera-only fusion (no BEV encoder, no BEV tokens in ScopeHead),
# the SurroundDepth-like baseline at otherwise identical settings.
_base_ = ['./bevscope_bevformer.py']

model = dict(bev_encoder=None, img_neck=None)
val_dataloader = dict(dataset=dict(frame_ids=[0]))
test_dataloader = val_dataloader
