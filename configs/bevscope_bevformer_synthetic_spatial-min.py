# Ablation: the spatial (cross-camera) sources compete in the temporal
# per-pixel minimum (FSM) instead of forming a term of their own.
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(spatial_mode='min')
