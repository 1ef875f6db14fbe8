# CenterHead (CenterPoint) for the ten nuScenes detection classes, as
# mmdet3d's centerpoint nuScenes configs: six tasks, the class order of
# their tasks (the dataset's labels follow it through metainfo.classes),
# Gaussian focal heatmap loss and L1 box loss (x0.25, velocity x0.2),
# rotated NMS. The BEV grid (train_cfg grid_size / voxel_size /
# point_cloud_range / out_size_factor and the bbox coder's) is not stated:
# BEVScope derives it from the BEV encoder, and a value given here must
# agree with it. A top config adds ``det_head`` to the model, the transforms
# below (and ObjectRangeFilter with the encoder's pc_range) to the train
# pipeline before PackSurroundInputs, ``det_metainfo`` to the datasets and
# NuScenesMetric to the evaluators (see bevscope_bevformer_det.py).
class_names = [
    'car', 'truck', 'construction_vehicle', 'bus', 'trailer', 'barrier',
    'motorcycle', 'bicycle', 'pedestrian', 'traffic_cone'
]
det_head = dict(
    type='CenterHead',
    tasks=[
        dict(num_class=1, class_names=['car']),
        dict(num_class=2, class_names=['truck', 'construction_vehicle']),
        dict(num_class=2, class_names=['bus', 'trailer']),
        dict(num_class=1, class_names=['barrier']),
        dict(num_class=2, class_names=['motorcycle', 'bicycle']),
        dict(num_class=2, class_names=['pedestrian', 'traffic_cone']),
    ],
    common_heads=dict(
        reg=(2, 2), height=(1, 2), dim=(3, 2), rot=(2, 2), vel=(2, 2)),
    share_conv_channel=64,
    bbox_coder=dict(
        type='CenterPointBBoxCoder',
        post_center_range=[-61.2, -61.2, -10.0, 61.2, 61.2, 10.0],
        max_num=500,
        score_threshold=0.1,
        code_size=9),
    separate_head=dict(type='SeparateHead', init_bias=-2.19, final_kernel=3),
    loss_cls=dict(type='mmdet.GaussianFocalLoss', reduction='mean'),
    loss_bbox=dict(type='mmdet.L1Loss', reduction='mean', loss_weight=0.25),
    norm_bbox=True,
    train_cfg=dict(
        dense_reg=1,
        gaussian_overlap=0.1,
        max_objs=500,
        min_radius=2,
        code_weights=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.2, 0.2]),
    test_cfg=dict(
        post_center_limit_range=[-61.2, -61.2, -10.0, 61.2, 61.2, 10.0],
        max_per_img=500,
        max_pool_nms=False,
        min_radius=[4, 12, 10, 1, 0.85, 0.175],
        score_threshold=0.1,
        nms_type='rotate',
        pre_max_size=1000,
        post_max_size=83,
        nms_thr=0.2))
# the dataset's labels in the head's class order
det_metainfo = dict(classes=class_names)
# boxes for the head, training only
det_train_transforms = [
    dict(
        type='LoadAnnotations3D',
        with_bbox_3d=True,
        with_label_3d=True,
        with_attr_label=False),
    dict(type='ObjectNameFilter', classes=class_names),
]
