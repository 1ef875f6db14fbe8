# Paper Table 3 at a budget where the curves flatten: the plain photometric
# loss against the adaptive one (weight S, the default), on the dynamic
# subset and moving objects. 36 epochs, 1512 steps on the default world:
# the long recipe's curves (docs/results/table1_long_curves.md) are still
# moving between 840 and 1050 steps (BEVFormer 0.232 -> 0.227, mean of 2
# seeds), so the budget goes half as far again, with the cosine stretched
# to it. Three seeds, paired, curves every 252 steps. A seed pair took
# ~2.1 s a step with both runs side by side on 2 cores (~55 min): one seed
# per sitting, `--seeds 0 --jobs 2`.
#   python tools/study.py configs/studies/table3_long.py
_base_ = ['./_base_/synthetic_long.py']

title = 'Table 3 at the long budget: the adaptive photometric loss'
eval_every = 252
cfg_options = {
    'train_cfg.max_epochs': 36,
    'param_scheduler.1.end': 36,
    'default_hooks.checkpoint.max_keep_ckpts': 1,
}
runs = [
    dict(
        name='plain photometric',
        config='configs/bevscope_bevformer_synthetic_long_no-adaptive.py'),
    dict(
        name='adaptive, SSIM',
        config='configs/bevscope_bevformer_synthetic_long.py'),
]
claims = [
    dict(
        claim='the adaptive loss helps on dynamic scenes (Table 3)',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='dynamic',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss helps on moving objects (Fig. 7)',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='moving_objects',
        metric='abs_rel'),
    dict(
        claim='the adaptive loss helps on all samples (Table 1)',
        better='adaptive, SSIM',
        worse='plain photometric',
        subset='',
        metric='abs_rel'),
]
