# BEVScope-BEVDet4D on the synthetic world: bevscope_bevdet_synthetic.py with
# the history frame's BEV aligned and concatenated (BEVDet4D).
#   python tools/train.py configs/bevscope_bevdet4d_synthetic.py
_base_ = ['./bevscope_bevdet_synthetic.py']

model = dict(bev_encoder=dict(type='BEVDet4DEncoder'))
