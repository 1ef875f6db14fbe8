# Joint depth and 3D detection with the BEVDet encoder: CenterHead on the
# 128x128 LSS BEV (BEVDet-tiny's grid and head), wired as
# bevscope_bevformer_det.py.
#   python tools/train.py configs/bevscope_bevdet_det.py
_base_ = ['./bevscope_bevdet.py', './_base_/det_heads/centerhead.py']

model = dict(det_head=_base_.det_head)
# boxes inside the BEV, inserted before PackSurroundInputs (the last)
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
# NuScenesMetric: the devkit's ground truth of the split from the tables
# under data_root, sample tokens and poses from the evaluated info file, the
# nuScenes version from the dataset's metainfo (the info file's).
val_evaluator = [
    _base_.val_evaluator,
    dict(
        type='NuScenesMetric',
        data_root=_base_.data_root,
        ann_file=_base_.data_root + _base_.val_dataloader.dataset.ann_file,
        metric='bbox')
]
test_evaluator = val_evaluator
