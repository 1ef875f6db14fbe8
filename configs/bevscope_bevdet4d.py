# BEVScope with the BEVDet4D encoder on nuScenes: the paper config with
# another BEV encoder (neck, encoder and ScopeHead patch size from
# _base_/bev_encoders/bevdet4d.py).
#   python tools/train.py configs/bevscope_bevdet4d.py
_base_ = [
    './_base_/models/bevscope.py', './_base_/bev_encoders/bevdet4d.py',
    './_base_/datasets/nuscenes_surround.py',
    './_base_/schedules/schedule_5e.py', './_base_/default_runtime.py'
]

model = dict(cam_names=_base_.cam_names, **_base_.bev_model)
