# The detection recipe (bevscope_bevformer_det-only_synthetic_long.py) on a
# backbone, neck and BEV encoder trained by self-supervised depth first (the
# long-budget BEVFormer recipe, bevscope_bevformer_synthetic_long.py):
# does depth without labels teach what detection needs? Point
# depth_checkpoint at your depth run:
#   python tools/train.py configs/bevscope_bevformer_synthetic_long.py
#   python tools/train.py \
#       configs/bevscope_bevformer_det-only_synthetic_long_depth-pretrained.py
_base_ = ['./bevscope_bevformer_det-only_synthetic_long.py']

depth_checkpoint = 'work_dirs/bevscope_bevformer_synthetic_long/epoch_25.pth'
pretrained = dict(type='Pretrained', checkpoint=depth_checkpoint)
model = dict(
    # the synthetic backbone's init_cfg is None (no ImageNet weights here)
    backbone=dict(
        init_cfg=dict(pretrained, _delete_=True, prefix='backbone.')),
    img_neck=dict(init_cfg=dict(pretrained, prefix='img_neck.')),
    bev_encoder=dict(init_cfg=dict(pretrained, prefix='bev_encoder.')))
