# Can the detection head learn? Detection alone (bevscope_bevformer_det-only_
# synthetic.py) on the first 4 training samples, evaluated on the same 4
# (SubsetNuScenesMetric: the devkit's mAP on exactly those samples), 300
# steps at a constant learning rate after a warm-up (docs/detection.md).
#   python tools/train.py \
#       configs/bevscope_bevformer_det-only_synthetic_overfit.py
_base_ = ['./bevscope_bevformer_det-only_synthetic.py']

num_samples = 4
ann_file = 'bevscope_infos_train.pkl'
train_dataloader = dict(dataset=dict(indices=num_samples))
# the training samples have no LiDAR depth: the test pipeline without it
test_pipeline = [
    t for t in _base_.test_pipeline
    if t['type'] not in ('LoadSparseDepth', 'LoadSurroundDenseDepth')
]
val_dataloader = dict(
    dataset=dict(
        ann_file=ann_file, indices=num_samples, pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = dict(
    _delete_=True,
    type='SubsetNuScenesMetric',
    data_root=_base_.data_root,
    ann_file=_base_.data_root + ann_file,
    metric='bbox')
test_evaluator = val_evaluator
optim_wrapper = dict(optimizer=dict(lr=1e-3))
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, end=20)
]
train_cfg = dict(max_epochs=75, val_interval=25)
default_hooks = dict(checkpoint=dict(interval=25, max_keep_ckpts=1))
