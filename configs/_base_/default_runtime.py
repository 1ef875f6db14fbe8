# Runtime shared by every BEVScope config: mmdet3d's, plus the plugin import.
_base_ = ['mmdet3d::_base_/default_runtime.py']

custom_imports = dict(
    imports=['projects.bevscope'], allow_failed_imports=False)

# mmdet3d's hooks less its Det3DVisualizationHook, which draws boxes and
# points, not depth.
default_hooks = dict(
    _delete_=True,
    timer=dict(type='IterTimerHook'),
    logger=dict(type='LoggerHook', interval=10),
    param_scheduler=dict(type='ParamSchedulerHook'),
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3),
    sampler_seed=dict(type='DistSamplerSeedHook'))

randomness = dict(seed=0)
