# Paper Table 5 on the synthetic world: BEV tokens from the learned patch
# embedding against average pooling and a 1x1 projection (same tokens).
#   python tools/study.py configs/studies/table5_patch_embed.py
_base_ = ['./_base_/synthetic.py']

title = 'Table 5: BEV patch embedding'
runs = [
    dict(
        name='patch embedding',
        config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='pooling + 1x1',
        config='configs/bevscope_bevformer_synthetic_no-patch-embed.py'),
]
claims = [
    dict(
        claim='patch embedding helps (Table 5)',
        better='patch embedding',
        worse='pooling + 1x1',
        subset='',
        metric='abs_rel'),
]
