# Control of joint training: the joint synthetic config with the depth
# losses off (detection alone trains backbone, neck, BEV encoder and head;
# depth head and pose net stay at their initial weights, so its depth table
# is that of an untrained decoder).
#   python tools/train.py configs/bevscope_bevformer_det-only_synthetic.py
_base_ = ['./bevscope_bevformer_det_synthetic.py']

model = dict(train_depth=False)
