# Joint depth and detection on the synthetic world with the BEVDet encoder:
# bevscope_bevdet_synthetic.py (20x20 BEV) with CenterHead, wired as
# bevscope_bevformer_det.py; at most one candidate per BEV cell.
#   python tools/train.py configs/bevscope_bevdet_det_synthetic.py
_base_ = ['./bevscope_bevdet_synthetic.py', './_base_/det_heads/centerhead.py']

model = dict(
    det_head=dict(
        _base_.det_head,
        bbox_coder=dict(_base_.det_head.bbox_coder, max_num=400)))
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
