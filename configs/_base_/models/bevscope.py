# BEVScope (paper Sec. III): a shared ResNet34 reads the six cameras, an FPN
# feeds the BEVFormer-base encoder, ScopeHead fuses every image scale with
# BEV patches (Z = 8 layers, 15x10 token grid) and decodes disparity; a
# ResNet18 pose net gives each camera's motion. Loss weights from the
# paper's appendix: SSIM 0.85, smoothness 1e-3, pose and depth consistency
# 1e-4. The top config sets ``cam_names`` from the dataset config.
# init_depth (project choice): the untrained head predicts 10 m rather than
# the sigmoid's 0.2 m, so that neighbouring views overlap from the start and
# the spatial loss anchors the metric scale before the small metric pulls of
# the consistency losses can drive the disparity into saturation.
_base_ = ['../bev_encoders/bevformer_base.py']

model = dict(
    type='BEVScope',
    data_preprocessor=dict(type='SurroundDepthDataPreprocessor'),
    backbone=dict(
        type='mmdet.ResNet',
        depth=34,
        out_indices=(0, 1, 2, 3),
        norm_eval=False,
        init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet34')),
    # in_channels come from the backbone; strides 8, 16, 32 and an extra 64
    # for the four levels of BEVFormer-base, as in BEVFormer.
    img_neck=dict(
        type='mmdet.FPN',
        out_channels=_base_.bev_encoder.embed_dims,
        start_level=1,
        add_extra_convs='on_output',
        num_outs=_base_.bev_encoder.num_levels,
        relu_before_extra_convs=True),
    bev_encoder=_base_.bev_encoder,
    # in_channels, num_cams and the BEV size come from backbone, cam_names
    # and bev_encoder. 200x200 BEV in 10x10 patches: 400 BEV tokens per
    # scale next to 6 x 150 image tokens (the paper gives no P; P = 20 would
    # make the five 256 x C_k x P x P embeddings 105 M parameters, P = 10
    # makes them 26 M).
    depth_head=dict(
        type='ScopeHead',
        patch_size=10,
        grid=(10, 15),
        num_layers=8,
        head_dims=32),
    pose_net=dict(
        type='SurroundPoseNet',
        encoder=dict(
            type='mmdet.ResNet',
            depth=18,
            in_channels=6,
            out_indices=(3, ),
            norm_eval=False),
        encoder_channels=512,
        pose_mode='per_camera',
        pretrained='torchvision://resnet18'),
    photometric_loss=dict(
        type='AdaptivePhotometricLoss', alpha=0.85, weight='one_minus_ssim'),
    smooth_loss=dict(type='SmoothnessLoss', loss_weight=1e-3),
    pose_loss=dict(type='PoseConsistencyLoss', loss_weight=1e-4),
    depth_cons_loss=dict(type='DepthConsistencyLoss', loss_weight=1e-4),
    sources=('temporal', 'spatial'),
    temporal_bev=True,
    min_depth=0.1,
    max_depth=80.0,
    init_depth=10.0)
