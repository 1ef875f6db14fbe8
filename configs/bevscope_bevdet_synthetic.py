# BEVScope-BEVDet on the synthetic world: the camera-only synthetic config
# plus BEVDet shrunk to a 20x20 BEV (5.12 m cells, as the BEVFormer
# synthetic config) of 32 context channels, 30 depth bins of 2 m, image
# features of 64 channels at stride 16, a one-layer-per-stage SECOND
# (strides 1, 2, 2; 32/64/128 channels) and SECONDFPN to 64 channels; 5x5
# BEV tokens.
#   python tools/train.py configs/bevscope_bevdet_synthetic.py
_base_ = [
    './bevscope_camera-only_synthetic.py', './_base_/bev_encoders/bevdet.py'
]

model = dict(
    img_neck=dict(_base_.bev_model.img_neck, out_channels=64),
    bev_encoder=dict(
        _base_.bev_model.bev_encoder,
        in_channels=64,
        context_channels=32,
        depth_bins=(1.0, 61.0, 2.0),
        bev_h=20,
        bev_w=20,
        bev_backbone=dict(
            type='SECOND',
            out_channels=[32, 64, 128],
            layer_nums=[1, 1, 1],
            layer_strides=[1, 2, 2]),
        bev_neck=dict(
            type='SECONDFPN',
            in_channels=[32, 64, 128],
            out_channels=[32, 16, 16],
            upsample_strides=[1, 2, 4])),
    depth_head=dict(patch_size=4))
