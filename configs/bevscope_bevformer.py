# BEVScope with the BEVFormer-base encoder on nuScenes (paper settings):
# ResNet34 (ImageNet), 352x640, Z = 8, 5 epochs, 1 sample (6 images) per GPU.
#   python tools/train.py configs/bevscope_bevformer.py
# Another encoder is another line in _base_ (see bevscope_bevdet.py).
_base_ = [
    './_base_/models/bevscope.py', './_base_/bev_encoders/bevformer_base.py',
    './_base_/datasets/nuscenes_surround.py',
    './_base_/schedules/schedule_5e.py', './_base_/default_runtime.py'
]

model = dict(cam_names=_base_.cam_names, **_base_.bev_model)
