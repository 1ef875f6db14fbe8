# Ablation: no focal normalisation; the network predicts metric depth
# directly for every camera, whatever its focal length.
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(focal_scale=None)
