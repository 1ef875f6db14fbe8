# BEVFormer-tiny BEV encoder (BEVFormer's bevformer_tiny config): 50x50 cells
# of 2.048 m over nuScenes' +-51.2 m, 3 layers of 256 channels, one image
# level (an FPN on the stride-32 stage, as BEVFormer-tiny's single level).
# ScopeHead cuts the 50x50 BEV into 5x5 patches: 100 BEV tokens per scale.
# A top config adds it to the model with ``model = dict(**_base_.bev_model)``.
bev_model = dict(
    img_neck=dict(
        type='mmdet.FPN', out_channels=256, start_level=3, num_outs=1),
    bev_encoder=dict(
        type='BEVFormerEncoder',
        embed_dims=256,
        bev_h=50,
        bev_w=50,
        pc_range=[-51.2, -51.2, -5.0, 51.2, 51.2, 3.0],
        num_layers=3,
        num_heads=8,
        num_levels=1,
        num_points_in_pillar=4,
        num_points_spatial=8,
        num_points_temporal=4,
        feedforward_channels=512,
        dropout=0.1),
    depth_head=dict(patch_size=5))
