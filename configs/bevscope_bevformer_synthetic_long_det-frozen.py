# As bevscope_bevformer_synthetic_long_det-pretrained.py with the
# detection-trained BEV encoder frozen (learning rate x0): the depth head
# reads a BEV made for detection, and only backbone, neck, depth head and
# pose net learn.
#   python tools/train.py \
#       configs/bevscope_bevformer_synthetic_long_det-frozen.py
_base_ = ['./bevscope_bevformer_synthetic_long_det-pretrained.py']

optim_wrapper = dict(
    paramwise_cfg=dict(custom_keys={'bev_encoder': dict(lr_mult=0.0)}))
