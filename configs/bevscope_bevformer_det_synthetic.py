# Joint depth and detection on the synthetic world: the make-demo config
# (bevscope_bevformer_synthetic.py, 20x20 BEV of 5.12 m cells) with
# CenterHead, wired as bevscope_bevformer_det.py, on a heatmap twice finer
# than the BEV: mmdet3d's SECONDFPN (a stride-2 deconvolution) makes the
# BEV 40x40 cells of 2.56 m (docs/detection.md: on the 20x20 BEV itself the
# head learns slower and boxes of one task share cells).
#   python tools/train.py configs/bevscope_bevformer_det_synthetic.py
_base_ = [
    './bevscope_bevformer_synthetic.py', './_base_/det_heads/centerhead.py'
]

det_upsample = 2
model = dict(
    det_neck=dict(
        type='SECONDFPN',
        in_channels=[_base_.embed_dims],
        out_channels=[_base_.embed_dims],
        upsample_strides=[det_upsample]),
    det_head=_base_.det_head)
train_pipeline = _base_.train_pipeline[:-1] + _base_.det_train_transforms + [
    dict(
        type='ObjectRangeFilter',
        point_cloud_range=_base_.model.bev_encoder.pc_range),
    _base_.train_pipeline[-1]
]
train_dataloader = dict(
    dataset=dict(pipeline=train_pipeline, metainfo=_base_.det_metainfo))
val_dataloader = dict(dataset=dict(metainfo=_base_.det_metainfo))
test_dataloader = val_dataloader
val_evaluator = [
    _base_.val_evaluator,
    dict(
        type='NuScenesMetric',
        data_root=_base_.data_root,
        ann_file=_base_.data_root + _base_.val_dataloader.dataset.ann_file,
        metric='bbox')
]
test_evaluator = val_evaluator
