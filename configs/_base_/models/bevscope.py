# BEVScope (paper Sec. III): a shared ResNet34 reads the six cameras, a neck
# feeds the BEV encoder, ScopeHead fuses every image scale with BEV patches
# (Z = 8 layers, 15x10 token grid) and decodes disparity; a ResNet18 pose
# net gives each camera's motion. No BEV encoder here (camera-only fusion):
# a top config adds one with ``**_base_.bev_model`` from
# ``../bev_encoders/*.py`` (neck, encoder and ScopeHead's patch size). Loss
# weights from the paper's appendix: SSIM 0.85, smoothness 1e-3, pose and
# depth consistency 1e-4. The top config sets ``cam_names`` from the dataset
# config.
# init_depth (project choice): the untrained head predicts 10 m rather than
# the sigmoid's 0.2 m, so that neighbouring views overlap from the start and
# the spatial loss anchors the metric scale before the small metric pulls of
# the consistency losses can drive the disparity into saturation.
model = dict(
    type='BEVScope',
    data_preprocessor=dict(type='SurroundDepthDataPreprocessor'),
    backbone=dict(
        type='mmdet.ResNet',
        depth=34,
        out_indices=(0, 1, 2, 3),
        norm_eval=False,
        init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet34')),
    # no img_neck / bev_encoder keys (BEVScope's defaults: None), so that a
    # top config can add them. in_channels, num_cams and the BEV size come
    # from backbone, cam_names and bev_encoder; the BEV patch size from the
    # encoder's config.
    depth_head=dict(
        type='ScopeHead', grid=(10, 15), num_layers=8, head_dims=32),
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
        # metres: the spatial views make depth metric, so the translation
        # must be too (0.5-1 m between sweeps); Monodepth2's 0.01 needs raw
        # outputs of 50-100, which Adam reaches in ~10^4 steps, and the
        # depth co-adapts to the too-small motions meanwhile (docs/model.md)
        translation_scale=1.0,
        pretrained='torchvision://resnet18'),
    # the adaptive weight S, the paper's stated aim (attend less to pixels
    # that change between frames); Eq. 7 read literally is 1 - S
    # ('one_minus_ssim'); S won the 3-seed study (docs/losses.md)
    photometric_loss=dict(
        type='AdaptivePhotometricLoss', alpha=0.85, weight='ssim'),
    smooth_loss=dict(type='SmoothnessLoss', loss_weight=1e-3),
    pose_loss=dict(type='PoseConsistencyLoss', loss_weight=1e-4),
    depth_cons_loss=dict(type='DepthConsistencyLoss', loss_weight=1e-4),
    sources=('temporal', 'spatial'),
    # the spatial views are the only metric cue: their own term, always
    # pulling, beside the temporal minimum (SurroundDepth's weight)
    spatial_mode='separate',
    spatial_weight=0.06,
    temporal_bev=True,
    min_depth=0.1,
    max_depth=80.0,
    init_depth=10.0,
    # focal-normalised depth (paper Sec. IV; SurroundDepth's 500 px at the
    # 352x640 input): metric depth = network depth * fx / focal_scale
    focal_scale=500.0)
