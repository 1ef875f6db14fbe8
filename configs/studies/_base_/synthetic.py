# What every study on the synthetic world shares: three seeds and the
# training budget, the paper's 5 epochs with the learning rate x0.1 for the
# last; on the default world (tools/create_synthetic_nuscenes.py, 42
# training samples) that is 210 steps of one sample (6 cameras x 3 frames),
# the budget of `make demo`. Only the last checkpoint is kept.
seeds = [0, 1, 2]
cfg_options = {
    'train_cfg.max_epochs': 5,
    'param_scheduler.1.milestones': [4],
    'default_hooks.checkpoint.max_keep_ckpts': 1,
}
