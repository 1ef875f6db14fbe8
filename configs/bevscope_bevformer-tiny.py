# BEVScope with the BEVFormer-tiny encoder on nuScenes: the paper config with
# another BEV encoder (neck, encoder and ScopeHead patch size from
# _base_/bev_encoders/bevformer_tiny.py).
#   python tools/train.py configs/bevscope_bevformer-tiny.py
_base_ = [
    './_base_/models/bevscope.py', './_base_/bev_encoders/bevformer_tiny.py',
    './_base_/datasets/nuscenes_surround.py',
    './_base_/schedules/schedule_5e.py', './_base_/default_runtime.py'
]

model = dict(cam_names=_base_.cam_names, **_base_.bev_model)
