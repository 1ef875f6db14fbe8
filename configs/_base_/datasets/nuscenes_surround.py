# nuScenes surround-view depth: 6 cameras x {t, t-1, t+1}, 352x640 input.
# Info files from `python tools/create_data.py nuscenes --root-path
# data/nuscenes --version v1.0-trainval`; paths are relative to data_root.
# The model base config holds custom_imports (projects.bevscope).
dataset_type = 'SurroundDepthDataset'
data_root = 'data/nuscenes/'
backend_args = None
cam_names = [
    'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
    'CAM_BACK_LEFT', 'CAM_BACK_RIGHT'
]
frame_ids = [0, -1, 1]  # index 0 is the target frame
# The temporal BEV's history: the previous keyframe (0.5 s earlier, as
# BEVFormer), loaded after the frames above in training and evaluation
# alike, for every variant (an encoder without history ignores it), so that
# all variants see the same samples and frames.
history_frame = 'prev_keyframe'
img_size = (352, 640)  # network input (H, W)

train_pipeline = [
    dict(type='LoadSurroundFrames', backend_args=backend_args),
    dict(type='SurroundResizeCrop', size=img_size),
    dict(type='SurroundColorJitter'),
    dict(type='PackSurroundInputs'),
]
test_pipeline = [
    dict(type='LoadSurroundFrames', backend_args=backend_args),
    dict(type='SurroundResizeCrop', size=img_size),
    dict(type='LoadSparseDepth', backend_args=backend_args),
    dict(type='PackSurroundInputs'),
]

train_dataloader = dict(
    batch_size=1,
    num_workers=4,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file='bevscope_infos_train.pkl',
        cam_names=cam_names,
        frame_ids=frame_ids,
        history_frame=history_frame,
        pipeline=train_pipeline,
        test_mode=False,
        backend_args=backend_args))
# evaluation reads the target frame (and the history frame)
val_dataloader = dict(
    batch_size=1,
    num_workers=4,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file='bevscope_infos_val.pkl',
        cam_names=cam_names,
        frame_ids=[0],
        history_frame=history_frame,
        pipeline=test_pipeline,
        test_mode=True,
        backend_args=backend_args))
test_dataloader = val_dataloader

val_evaluator = dict(type='SurroundDepthMetric')
test_evaluator = val_evaluator
