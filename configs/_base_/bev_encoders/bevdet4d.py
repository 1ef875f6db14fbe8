# BEVDet4D BEV encoder: BEVDet's settings; the history frame's pooled BEV,
# aligned by the ego motion, is concatenated with the current one, so the
# BEV backbone reads 2 x 64 channels (filled in by the encoder).
_base_ = ['./bevdet.py']

bev_model = dict(bev_encoder=dict(type='BEVDet4DEncoder'))
