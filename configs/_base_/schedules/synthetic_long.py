# A long budget on the synthetic world (issue 29): 25 epochs (1050 steps
# on the default world's 42 training samples), a linear warm-up over the
# first epoch, then a cosine decay per step to 1e-5 from the synthetic
# configs' 3e-4. With the pose net's translation in metres (the base model)
# validation Abs Rel falls to the end of it (docs/model.md "Longer
# budgets"). The names are its own, so that a top config lists this file
# beside an encoder's synthetic config and picks the schedule:
#   _base_ = ['./bevscope_bevformer_synthetic.py',
#             './_base_/schedules/synthetic_long.py']
#   param_scheduler = _base_.long_param_scheduler
#   train_cfg = dict(max_epochs=_base_.long_max_epochs, val_interval=5)
long_max_epochs = 25
long_param_scheduler = [
    dict(
        type='LinearLR',
        start_factor=0.1,
        by_epoch=True,
        begin=0,
        end=1,
        convert_to_iter_based=True),
    dict(
        type='CosineAnnealingLR',
        by_epoch=True,
        begin=1,
        end=long_max_epochs,
        eta_min=1e-5,
        convert_to_iter_based=True)
]
