# Ablation: no temporal BEV. Every BEV is built from the target frame
# alone; same model, parameters, samples and frames as the parent.
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(temporal_bev=False)
