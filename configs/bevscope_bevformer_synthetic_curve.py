# Learning curves of the synthetic BEVFormer recipe at the long budget
# (bevscope_bevformer_synthetic_long.py: 25 epochs, 1050 steps, cosine
# decay): validation every epoch (42 steps on the default world) on the
# val scene and, through SplitsValLoop, on the training samples seen
# through the test pipeline (no jitter; training infos carry no LiDAR GT)
# against the world's dense true depth; keys train/depth/... in the log
# and scalars.json.
#   python tools/train.py configs/bevscope_bevformer_synthetic_curve.py
_base_ = ['./bevscope_bevformer_synthetic_long.py']

train_cfg = dict(val_interval=1)
train_eval_pipeline = [
    t for t in _base_.test_pipeline if t['type'] != 'LoadSparseDepth'
]
val_cfg = dict(
    type='SplitsValLoop',
    extra_splits=dict(
        train=dict(
            dataloader=dict(
                _base_.val_dataloader,
                dataset=dict(
                    _base_.val_dataloader.dataset,
                    ann_file='bevscope_infos_train.pkl',
                    pipeline=train_eval_pipeline)),
            evaluator=dict(type='SurroundDepthMetric', gt='dense'))))
