# 5 epochs (paper appendix), Adam at 1e-4 as in Monodepth2 / SurroundDepth,
# x0.1 for the last epoch. foreach: one batched update of all parameters
# (PyTorch's default on CUDA; on the CPU a fifth less time in Adam).
optim_wrapper = dict(
    type='OptimWrapper', optimizer=dict(type='Adam', lr=1e-4, foreach=True))
param_scheduler = [
    dict(type='MultiStepLR', by_epoch=True, milestones=[4], gamma=0.1)
]
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=5, val_interval=5)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
# The paper trains 1 sample (6 images) per GPU; the GPU count is not given,
# 8 is assumed for the reference learning rate.
auto_scale_lr = dict(enable=False, base_batch_size=8)
