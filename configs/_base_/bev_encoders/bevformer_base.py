# BEVFormer-base BEV encoder: 200x200 cells of 0.512 m, 6 layers, four image
# feature levels; otherwise as the tiny one.
_base_ = ['./bevformer_tiny.py']

bev_encoder = dict(bev_h=200, bev_w=200, num_layers=6, num_levels=4)
