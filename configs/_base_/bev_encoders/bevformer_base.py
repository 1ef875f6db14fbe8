# BEVFormer-base BEV encoder (BEVFormer's bevformer_base config): 200x200
# cells of 0.512 m, 6 layers, four image levels (an FPN on strides 8, 16, 32
# and an extra stride-64 level, as BEVFormer); otherwise as the tiny one.
# ScopeHead cuts the BEV into 10x10 patches: 400 BEV tokens per scale next to
# 6 x 150 image tokens (the paper gives no P; P = 20 would make the five
# 256 x C_k x P x P embeddings 105 M parameters, P = 10 makes them 26 M).
_base_ = ['./bevformer_tiny.py']

bev_model = dict(
    img_neck=dict(
        start_level=1,
        add_extra_convs='on_output',
        num_outs=4,
        relu_before_extra_convs=True),
    bev_encoder=dict(bev_h=200, bev_w=200, num_layers=6, num_levels=4),
    depth_head=dict(patch_size=10))
