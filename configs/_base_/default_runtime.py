# Runtime shared by every BEVScope config: mmdet3d's, plus the plugin import.
_base_ = ['mmdet3d::_base_/default_runtime.py']

custom_imports = dict(
    imports=['projects.bevscope'], allow_failed_imports=False)

default_hooks = dict(
    logger=dict(type='LoggerHook', interval=10),
    checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3),
    # mmdet3d's Det3DVisualizationHook draws boxes and points, not depth.
    visualization=None)

randomness = dict(seed=0)
