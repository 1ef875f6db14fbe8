# BEVScope-BEVFormer on the synthetic nuScenes-format world, sized for a
# 2-core CPU: the paper config's model, losses, schedule and runtime with the
# synthetic dataset and smaller sizes, random initial weights.
#   python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
#   python tools/create_data.py nuscenes --root-path data/nuscenes-synthetic \
#       --out-dir data/nuscenes-synthetic --version v1.0-mini
#   python tools/train.py configs/bevscope_bevformer_synthetic.py
_base_ = ['./bevscope_bevformer.py']

# Data: the synthetic world at a 96x160 input (the parent's pipelines with
# the resize swapped).
data_root = 'data/nuscenes-synthetic/'
img_size = (96, 160)
resize = dict(type='SurroundResizeCrop', size=img_size)
train_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.train_pipeline
]
test_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.test_pipeline
]
train_dataloader = dict(
    num_workers=2, dataset=dict(data_root=data_root, pipeline=train_pipeline))
val_dataloader = dict(
    num_workers=2, dataset=dict(data_root=data_root, pipeline=test_pipeline))
test_dataloader = val_dataloader
# The 5 epochs of the paper are ~210 steps here: a 3x learning rate after a
# short warm-up makes them enough.
optim_wrapper = dict(optimizer=dict(lr=3e-4))
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, end=20),
    dict(type='MultiStepLR', by_epoch=True, milestones=[4], gamma=0.1)
]

# Sizes: ResNet18 of half width (32..256 channels), a 20x20 BEV of 64
# channels from the stride-32 level, 3x5 image tokens per camera and 5x5 BEV
# tokens, Z = 2; a quarter-width ResNet18 pose encoder.
embed_dims = 64
model = dict(
    backbone=dict(depth=18, base_channels=32, init_cfg=None),
    img_neck=dict(
        out_channels=embed_dims,
        start_level=3,
        num_outs=1,
        add_extra_convs=False),
    bev_encoder=dict(
        embed_dims=embed_dims,
        bev_h=20,
        bev_w=20,
        num_layers=2,
        num_heads=4,
        num_levels=1,
        feedforward_channels=2 * embed_dims),
    depth_head=dict(patch_size=4, grid=(3, 5), num_layers=2),
    pose_net=dict(
        encoder=dict(base_channels=16), encoder_channels=128, pretrained=None))
