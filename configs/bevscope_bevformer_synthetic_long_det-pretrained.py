# Depth on a BEV encoder trained for detection first (issue "Make the BEV
# matter"): the long-budget BEVFormer recipe (bevscope_bevformer_synthetic_
# long.py) with image backbone, neck and BEV encoder initialised from the
# detection recipe's checkpoint (bevscope_bevformer_det-only_synthetic_
# long.py; mmengine's Pretrained init, one prefix per module), then all
# fine-tuned; depth head and pose net start from scratch. Train the
# detector first, or point det_checkpoint at yours:
#   python tools/train.py configs/bevscope_bevformer_det-only_synthetic_long.py
#   python tools/train.py \
#       configs/bevscope_bevformer_synthetic_long_det-pretrained.py
_base_ = ['./bevscope_bevformer_synthetic_long.py']

det_checkpoint = \
    'work_dirs/bevscope_bevformer_det-only_synthetic_long/epoch_70.pth'
pretrained = dict(type='Pretrained', checkpoint=det_checkpoint)
model = dict(
    # the synthetic backbone's init_cfg is None (no ImageNet weights here)
    backbone=dict(
        init_cfg=dict(pretrained, _delete_=True, prefix='backbone.')),
    img_neck=dict(init_cfg=dict(pretrained, prefix='img_neck.')),
    bev_encoder=dict(init_cfg=dict(pretrained, prefix='bev_encoder.')))
