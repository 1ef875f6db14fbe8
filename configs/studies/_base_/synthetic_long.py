# What the long-budget studies on the synthetic world share: three seeds, the
# budget of each run's own `_long` config (25 epochs, 1050 steps on the default
# world; configs/_base_/schedules/synthetic_long.py), a validation of the
# test split every 5 epochs for the learning curves, only the last
# checkpoint kept.
seeds = [0, 1, 2]
eval_every = 210
cfg_options = {'default_hooks.checkpoint.max_keep_ckpts': 1}
