# Camera-only fusion (no BEV encoder, no BEV tokens) on the synthetic
# nuScenes-format world, sized for a 2-core CPU: the paper config's model,
# losses, schedule and runtime with the synthetic dataset and smaller sizes,
# random initial weights. Each bevscope_<encoder>_synthetic.py adds its
# encoder to this config, so all synthetic variants share data and sizes.
#   python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
#   python tools/create_data.py nuscenes --root-path data/nuscenes-synthetic \
#       --out-dir data/nuscenes-synthetic --version v1.0-mini
#   python tools/train.py configs/bevscope_camera-only_synthetic.py
_base_ = [
    './_base_/models/bevscope.py', './_base_/datasets/synthetic_surround.py',
    './_base_/schedules/schedule_5e.py', './_base_/default_runtime.py'
]

# Data: the synthetic world at a 96x160 input (the base pipelines with the
# resize swapped).
img_size = (96, 160)
resize = dict(type='SurroundResizeCrop', size=img_size)
train_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.train_pipeline
]
# Evaluation also scores against the world's dense true depth (beside the
# LiDAR protocol, keys prefixed ``dense/``; docs/synthetic.md).
test_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.test_pipeline
] + [dict(type='LoadSurroundDenseDepth')]
train_dataloader = dict(num_workers=2, dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(num_workers=2, dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = dict(type='SurroundDepthMetric', gt=('lidar', 'dense'))
test_evaluator = val_evaluator
# The 5 epochs of the paper are ~210 steps here: a 3x learning rate after a
# short warm-up makes them enough.
optim_wrapper = dict(optimizer=dict(lr=3e-4))
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, end=20),
    dict(type='MultiStepLR', by_epoch=True, milestones=[4], gamma=0.1)
]

# Sizes: ResNet18 of half width (32..256 channels), 3x5 image tokens per
# camera, Z = 2; a quarter-width ResNet18 pose encoder. The reference focal
# length scales with the input width (the paper's 500 px at 640 px wide):
# with 500 at 160 px (fx ~126) every metric depth would be capped at 20 m.
model = dict(
    cam_names=_base_.cam_names,
    focal_scale=500.0 * img_size[1] / 640,
    backbone=dict(depth=18, base_channels=32, init_cfg=None),
    depth_head=dict(grid=(3, 5), num_layers=2),
    pose_net=dict(
        encoder=dict(base_channels=16), encoder_channels=128, pretrained=None))
# Depth mosaics of three fixed val samples at each validation, sent to the
# visualizer's backends (LocalVisBackend: <work_dir>/<timestamp>/vis_data/
# vis_image/depth_<token>_<iter>.png; TensorBoard: docs/visualisation.md),
# beside the default runtime's hooks.
custom_hooks = _base_.custom_hooks + [
    dict(type='SurroundDepthVisHook', num_samples=3)
]
