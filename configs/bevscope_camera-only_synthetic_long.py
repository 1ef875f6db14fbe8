# Camera-only fusion on the synthetic world at the long budget: 25 epochs
# (1050 steps on the default world), warm-up and cosine decay
# (configs/_base_/schedules/synthetic_long.py), a checkpoint and a
# validation every 5 epochs; Table 1's baseline beside
# bevscope_bevformer_synthetic_long.py.
#   python tools/train.py configs/bevscope_camera-only_synthetic_long.py
_base_ = [
    './bevscope_camera-only_synthetic.py',
    './_base_/schedules/synthetic_long.py'
]

param_scheduler = _base_.long_param_scheduler
train_cfg = dict(max_epochs=_base_.long_max_epochs, val_interval=5)
default_hooks = dict(checkpoint=dict(interval=5, max_keep_ckpts=-1))
