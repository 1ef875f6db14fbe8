# BEVFormer-tiny BEV encoder: 50x50 cells of 2.048 m over nuScenes' range,
# 3 layers, one image feature level (the neck's out_channels must equal
# embed_dims). A model config uses it as ``bev_encoder=_base_.bev_encoder``.
bev_encoder = dict(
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
    dropout=0.1)
