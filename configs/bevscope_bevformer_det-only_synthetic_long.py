# The detection recipe on the synthetic world: detection alone
# (bevscope_bevformer_det-only_synthetic.py, CenterHead on the 40x40
# upsampled BEV) for 70 epochs (2940 steps of one sample on the default
# world), the BEV frame and boxes turned by a random angle each sample
# (SurroundBEVRotate, against memorising the training layouts), learning
# rate 1e-3 after a 1-epoch warm-up, cosine decay to 1e-5; a validation
# (depth of the untrained decoder and NuScenesMetric) every 10 epochs. Its
# checkpoint is also the detection-pretrained BEV encoder of
# bevscope_bevformer_synthetic_long_det-pretrained.py. docs/detection.md
# has what it reaches (it does not yet generalise far).
#   python tools/train.py configs/bevscope_bevformer_det-only_synthetic_long.py
_base_ = [
    './bevscope_bevformer_det-only_synthetic.py',
    './_base_/schedules/synthetic_long.py'
]

# before ObjectRangeFilter and PackSurroundInputs (the last two)
train_pipeline = _base_.train_pipeline[:-2] + [dict(type='SurroundBEVRotate')
                                               ] + _base_.train_pipeline[-2:]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))

# the long schedule's warm-up and cosine decay, over 70 epochs
det_max_epochs = 70
optim_wrapper = dict(optimizer=dict(lr=1e-3))
warm_up, cosine = _base_.long_param_scheduler
param_scheduler = [warm_up, dict(cosine, end=det_max_epochs)]
train_cfg = dict(max_epochs=det_max_epochs, val_interval=10)
default_hooks = dict(checkpoint=dict(interval=10, max_keep_ckpts=2))
