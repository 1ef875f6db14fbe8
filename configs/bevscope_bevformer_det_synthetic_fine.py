# Joint depth and detection on the synthetic world with a detection heatmap
# 4x finer than the 20x20 BEV: mmdet3d's SECONDFPN upsamples the BEV
# (deconvolution, stride 4) to 80x80 cells of 1.28 m for CenterHead
# (docs/detection.md "A finer heatmap").
#   python tools/train.py configs/bevscope_bevformer_det_synthetic_fine.py
_base_ = ['./bevscope_bevformer_det_synthetic.py']

det_upsample = 4
model = dict(
    det_neck=dict(
        type='SECONDFPN',
        in_channels=[_base_.embed_dims],
        out_channels=[_base_.embed_dims],
        upsample_strides=[det_upsample]),
    det_head=dict(bbox_coder=dict(max_num=500)))
