# Ablation (paper Table 5): BEV tokens by average pooling and a 1x1
# projection instead of the learned P x P patch embedding (same token count).
_base_ = ['./bevscope_bevformer_synthetic.py']

model = dict(depth_head=dict(patch_embed=False))
