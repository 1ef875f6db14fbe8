# BEVScope-BEVFormer on the synthetic nuScenes-format world, sized for a
# 2-core CPU: the paper config's model, losses, schedule and runtime with the
# synthetic dataset and smaller sizes, random initial weights.
#   python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
#   python tools/create_data.py nuscenes --root-path data/nuscenes-synthetic \
#       --out-dir data/nuscenes-synthetic --version v1.0-mini
#   python tools/train.py configs/bevscope_bevformer_synthetic.py
# mmengine refuses two bases that set the same keys, so this lists the bases
# of bevscope_bevformer.py with the synthetic dataset in place of nuScenes
# and repeats its two settings (cam_names, frame t-1 for evaluation).
_base_ = [
    './_base_/models/bevscope.py', './_base_/datasets/synthetic_surround.py',
    './_base_/schedules/schedule_5e.py', './_base_/default_runtime.py'
]

val_dataloader = dict(
    num_workers=2, dataset=dict(frame_ids=[0, -1], missing_adjacent='repeat'))
test_dataloader = val_dataloader
train_dataloader = dict(num_workers=2)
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
    cam_names=_base_.cam_names,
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
