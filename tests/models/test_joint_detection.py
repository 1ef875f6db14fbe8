"""Joint depth and 3D detection: mmdet3d's CenterHead on the BEVScope BEV.

A tiny model (BEVFormer encoder on a non-square BEV with cells of
different size along x and y, so a swapped axis shows) carries the
CenterHead of ``configs/_base_/det_heads/centerhead.py``; data come from
the generated test world through the detection config's pipelines.
"""
import copy
import re
from pathlib import Path

import pytest
import torch
from mmdet3d.registry import DATASETS, METRICS, MODELS
from mmengine.dataset import pseudo_collate
from mmengine.optim import OptimWrapper
from mmengine.registry import init_default_scope
from mmengine.structures import InstanceData

from projects.bevscope.utils import load_config
import tiny

init_default_scope('mmdet3d')

ROOT = Path(__file__).resolve().parents[2]
DET_CONFIG = ROOT / 'configs' / 'bevscope_bevformer_det_synthetic.py'
CAMS = [
    'CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK',
    'CAM_BACK_LEFT', 'CAM_BACK_RIGHT'
]
# (Hb, Wb) and extent: 3.0 m cells along x, 2.6 m along y, covering the
# nuScenes evaluation ranges (<= 50 m from the ego)
BEV_SHAPE = (40, 36)
PC_RANGE = [-54.0, -52.0, -5.0, 54.0, 52.0, 3.0]
IMG_SIZE = (64, 96)


@pytest.fixture(scope='module')
def det_cfg():
    return load_config(str(DET_CONFIG))


def tiny_det_head(det_cfg, **kwargs):
    head = copy.deepcopy(det_cfg.model.det_head.to_dict())
    head.update(share_conv_channel=8)
    head['separate_head']['head_conv'] = 8
    head['bbox_coder']['max_num'] = 200
    head.update(kwargs)
    return head


def tiny_model_cfg(det_head=None, **kwargs):
    cfg = tiny.bevscope(
        CAMS,
        tiny.bevformer(
            embed_dims=8,
            bev_h=BEV_SHAPE[0],
            bev_w=BEV_SHAPE[1],
            pc_range=PC_RANGE,
            feedforward_channels=16),
        neck_channels=8,
        data_preprocessor=dict(type='SurroundDepthDataPreprocessor'),
        pose_loss=dict(type='PoseConsistencyLoss', loss_weight=1e-4),
        det_head=det_head)
    cfg.update(kwargs)
    return cfg


def det_dataset(det_cfg, infos, split, **kwargs):
    """The det config's dataset of ``split`` on the test world, small."""
    loader = det_cfg.train_dataloader if split == 'train' else \
        det_cfg.val_dataloader
    ds = copy.deepcopy(loader.dataset.to_dict())
    resize = dict(type='SurroundResizeCrop', size=IMG_SIZE)
    pipeline = [
        resize if t['type'] == resize['type'] else t for t in ds['pipeline']
    ]
    for t in pipeline:
        if t['type'] == 'ObjectRangeFilter':
            t['point_cloud_range'] = PC_RANGE
    ds.update(
        data_root=infos['data_root'],
        ann_file=infos[split],
        cam_names=CAMS,
        pipeline=pipeline,
        **kwargs)
    return DATASETS.build(ds)


@pytest.fixture(scope='module')
def train_batch(det_cfg, synthetic_infos):
    """One training sample with its boxes, frames 0 and +1 (cheap)."""
    dataset = det_dataset(
        det_cfg,
        synthetic_infos,
        'train',
        frame_ids=[0, 1],
        history_frame=None)
    return pseudo_collate([dataset[0]])


@pytest.fixture(scope='module')
def train_losses(det_cfg, train_batch):
    """Losses of one batch: depth-only, joint and detection-only (x0.5)
    models of one seed (the head, built last, draws after all the rest)."""
    models, losses = {}, {}
    for name, det_head, kwargs in (('depth', None, {}),
                                   ('joint', tiny_det_head(det_cfg),
                                    {}), ('det_only', tiny_det_head(det_cfg),
                                          dict(
                                              train_depth=False,
                                              det_loss_weight=0.5))):
        torch.manual_seed(0)
        models[name] = MODELS.build(tiny_model_cfg(det_head, **kwargs))
        models[name].train()
        data = models[name].data_preprocessor(copy.deepcopy(train_batch), True)
        losses[name] = models[name].loss(**data)
    return models, losses


# ----------------------------------------------------------------------
# build-time: the grid, the classes
# ----------------------------------------------------------------------
def test_head_grid_is_the_encoders(det_cfg):
    model = tiny.build(tiny_model_cfg(tiny_det_head(det_cfg)))
    head = model.det_head
    cell_x = (PC_RANGE[3] - PC_RANGE[0]) / BEV_SHAPE[1]
    cell_y = (PC_RANGE[4] - PC_RANGE[1]) / BEV_SHAPE[0]
    assert head.train_cfg['grid_size'][:2] == [BEV_SHAPE[1], BEV_SHAPE[0]]
    assert head.train_cfg['voxel_size'][:2] == pytest.approx([cell_x, cell_y])
    assert head.train_cfg['point_cloud_range'] == PC_RANGE
    assert head.bbox_coder.pc_range == PC_RANGE[:2]
    assert head.bbox_coder.voxel_size == pytest.approx([cell_x, cell_y])
    assert head.bbox_coder.out_size_factor == 1
    bev = torch.zeros(2, 8, *BEV_SHAPE)
    heatmap = head([bev])[0][0]['heatmap']
    assert heatmap.shape[-2:] == BEV_SHAPE
    # a box centre lands in the BEV cell that holds it (row = y, column = x)
    centre = torch.tensor([[30.0, -20.0, 0.0, 4.0, 2.0, 1.5, 0.3, 0., 0.]])
    from mmdet3d.structures import LiDARInstance3DBoxes
    gt = InstanceData(
        bboxes_3d=LiDARInstance3DBoxes(centre, box_dim=9),
        labels_3d=torch.tensor([0]))
    hm = head.get_targets([gt])[0][0][0, 0]
    row, col = divmod(int(hm.flatten().argmax()), BEV_SHAPE[1])
    assert col == int((30.0 - PC_RANGE[0]) / cell_x)
    assert row == int((-20.0 - PC_RANGE[1]) / cell_y)


def test_consistent_explicit_grid_builds(det_cfg):
    """A config that states the grid (stride 4) the way mmdet3d's do."""
    s = 4
    cell = [(PC_RANGE[3] - PC_RANGE[0]) / BEV_SHAPE[1] / s,
            (PC_RANGE[4] - PC_RANGE[1]) / BEV_SHAPE[0] / s]
    head = tiny_det_head(det_cfg)
    head['train_cfg'].update(
        grid_size=[BEV_SHAPE[1] * s, BEV_SHAPE[0] * s, 40],
        voxel_size=cell + [0.2],
        out_size_factor=s,
        point_cloud_range=PC_RANGE)
    head['bbox_coder'].update(
        pc_range=PC_RANGE[:2], voxel_size=cell, out_size_factor=s)
    head['test_cfg'].update(voxel_size=cell, out_size_factor=s)
    model = tiny.build(tiny_model_cfg(head))
    assert model.det_head.train_cfg['grid_size'][:2] == [
        BEV_SHAPE[1] * s, BEV_SHAPE[0] * s
    ]


@pytest.mark.parametrize(
    'part, key, value',
    [
        ('train_cfg', 'voxel_size', [3.0, 3.0, 8.0]),  # y cell is 2.6 m
        ('train_cfg', 'grid_size', [40, 36, 1]),  # (Hb, Wb) swapped
        ('train_cfg', 'point_cloud_range', [-51.2, -51.2, -5, 51.2, 51.2, 3]),
        ('bbox_coder', 'pc_range', [-52.0, -54.0]),
        ('bbox_coder', 'voxel_size', [2.6, 3.0]),
        ('test_cfg', 'voxel_size', [3.0, 3.0]),
        ('bbox_coder', 'out_size_factor', 8),  # train_cfg's is 4
        ('bbox_coder', 'max_num', 2000),  # more than the 1440 cells
    ])
def test_grid_disagreement_is_a_build_error(det_cfg, part, key, value):
    head = tiny_det_head(det_cfg)
    if key == 'out_size_factor':
        head['train_cfg'][key] = 4
    head[part][key] = value
    with pytest.raises(ValueError, match=re.escape(f'{part}.{key}={value}')):
        MODELS.build(tiny_model_cfg(head))


def det_neck(stride, channels=8):
    """mmdet3d's SECONDFPN upsampling the BEV ``stride`` times."""
    return dict(
        type='SECONDFPN',
        in_channels=[channels],
        out_channels=[channels],
        upsample_strides=[stride])


def test_det_neck_gives_the_head_a_finer_grid(det_cfg):
    """Stride 2: the head's cells halve, over the same range, and a box
    centre lands in the fine cell that holds it."""
    model = tiny.build(
        tiny_model_cfg(tiny_det_head(det_cfg), det_neck=det_neck(2)))
    head = model.det_head
    fine = (BEV_SHAPE[0] * 2, BEV_SHAPE[1] * 2)
    cell_x = (PC_RANGE[3] - PC_RANGE[0]) / fine[1]
    cell_y = (PC_RANGE[4] - PC_RANGE[1]) / fine[0]
    assert head.train_cfg['grid_size'][:2] == [fine[1], fine[0]]
    assert head.train_cfg['voxel_size'][:2] == pytest.approx([cell_x, cell_y])
    assert head.bbox_coder.voxel_size == pytest.approx([cell_x, cell_y])
    assert head.train_cfg['point_cloud_range'] == PC_RANGE
    feats = model.det_feats(torch.zeros(2, 8, *BEV_SHAPE))
    assert head(feats)[0][0]['heatmap'].shape[-2:] == fine
    from mmdet3d.structures import LiDARInstance3DBoxes
    gt = InstanceData(
        bboxes_3d=LiDARInstance3DBoxes(
            torch.tensor([[30.0, -20.0, 0.0, 4.0, 2.0, 1.5, 0.3, 0., 0.]]),
            box_dim=9),
        labels_3d=torch.tensor([0]))
    hm = head.get_targets([gt])[0][0][0, 0]
    row, col = divmod(int(hm.flatten().argmax()), fine[1])
    assert (row, col) == (int(
        (-20.0 - PC_RANGE[1]) / cell_y), int((30.0 - PC_RANGE[0]) / cell_x))
    assert 'det_neck.deblocks.0.0.weight' in model.state_dict()


def test_det_neck_that_does_not_subdivide_is_a_build_error(det_cfg):
    neck = det_neck(2)
    neck.update(upsample_strides=[0.5])  # a strided conv: 20x18
    with pytest.raises(ValueError, match='det_neck turns the 40x36 BEV'):
        MODELS.build(tiny_model_cfg(tiny_det_head(det_cfg), det_neck=neck))


def test_in_channels_disagreement_is_a_build_error(det_cfg):
    with pytest.raises(ValueError, match='in_channels=16'):
        MODELS.build(tiny_model_cfg(tiny_det_head(det_cfg, in_channels=16)))


def test_unknown_class_is_a_build_error(det_cfg, synthetic_infos):
    head = tiny_det_head(det_cfg)
    head['tasks'][0]['class_names'] = ['lorry']
    with pytest.raises(ValueError, match="'lorry'"):
        MODELS.build(tiny_model_cfg(head))
    head = tiny_det_head(det_cfg)
    head['tasks'][1]['class_names'] = ['car', 'truck']  # car twice
    with pytest.raises(ValueError, match="'car'"):
        MODELS.build(tiny_model_cfg(head))
    cfg = copy.deepcopy(det_cfg)
    cfg.val_dataloader.dataset.metainfo = dict(classes=['car', 'lorry'])
    with pytest.raises(ValueError, match="'lorry'"):
        det_dataset(cfg, synthetic_infos, 'val')


def test_det_head_needs_a_bev_and_det_only_a_head(det_cfg):
    with pytest.raises(ValueError, match='bev_encoder'):
        MODELS.build(
            tiny_model_cfg(
                tiny_det_head(det_cfg), bev_encoder=None, img_neck=None))
    with pytest.raises(ValueError, match='det_head'):
        MODELS.build(tiny_model_cfg(None, train_depth=False))
    with pytest.raises(ValueError, match='det_neck feeds a det_head'):
        MODELS.build(tiny_model_cfg(None, det_neck=det_neck(2)))


def test_heatmap_prior_is_applied(det_cfg):
    """mmdet3d never runs SeparateHead.init_weights (nn.ModuleList)."""
    model = tiny.build(tiny_model_cfg(tiny_det_head(det_cfg)))
    init_bias = det_cfg.model.det_head.separate_head.init_bias
    for task in model.det_head.task_heads:
        assert torch.allclose(task.heatmap[-1].bias, torch.tensor(init_bias))


# ----------------------------------------------------------------------
# training
# ----------------------------------------------------------------------
def test_train_pipeline_loads_boxes_in_head_order(det_cfg, train_batch):
    names = [n for t in det_cfg.model.det_head.tasks for n in t.class_names]
    assert names == list(det_cfg.train_dataloader.dataset.metainfo.classes)
    for sample in train_batch['data_samples']:
        gt = sample.gt_instances_3d
        assert len(gt) > 0 and gt.bboxes_3d.tensor.shape[1] == 9
        assert gt.labels_3d.min() >= 0 and gt.labels_3d.max() < len(names)
        assert gt.bboxes_3d.in_range_bev(
            [PC_RANGE[0], PC_RANGE[1], PC_RANGE[3], PC_RANGE[4]]).all()


def grad_sum(module):
    """Summed absolute gradient of a module's parameters (0 if none)."""
    return float(
        sum(p.grad.abs().sum() for p in module.parameters()
            if p.grad is not None))


def test_without_det_head_nothing_changes(train_losses, train_batch):
    models, losses = train_losses
    depth, joint = models['depth'].state_dict(), models['joint'].state_dict()
    assert not any(k.startswith('det_head') for k in depth)
    assert set(joint) - set(depth) == {
        k
        for k in joint if k.startswith('det_head.')
    }
    for k, v in depth.items():
        assert torch.equal(v, joint[k]), k
    assert set(losses['joint']) == set(
        losses['depth']) | {'loss_det_heatmap', 'loss_det_bbox'}
    for k, v in losses['depth'].items():
        # the same weights and inputs through the same depth ops (the
        # detection head only adds terms): equal up to float32 rounding of
        # other kernel choices, far inside rtol 1e-5
        assert torch.allclose(v, losses['joint'][k]), k
    models['depth'].eval()
    with torch.no_grad():
        pred = models['depth'].test_step(copy.deepcopy(train_batch))[0]
    assert 'pred_instances_3d' not in pred and 'pred_depth' in pred


def test_det_gradients_reach_bev_encoder_and_backbone(train_losses):
    models, losses = train_losses
    model = models['joint']
    model.zero_grad()
    sum(v for k, v in losses['joint'].items()
        if k.startswith('loss_det_')).backward()
    assert grad_sum(model.backbone) > 0
    assert grad_sum(model.img_neck) > 0
    assert grad_sum(model.bev_encoder) > 0
    assert grad_sum(model.depth_head) == 0 and grad_sum(model.pose_net) == 0


def test_det_loss_weight_and_det_only_control(train_losses):
    models, losses = train_losses
    assert set(losses['det_only']) == {'loss_det_heatmap', 'loss_det_bbox'}
    for k in ('loss_det_heatmap', 'loss_det_bbox'):
        assert losses['joint'][k] > 0
        assert torch.allclose(losses['det_only'][k], 0.5 * losses['joint'][k])
    model = models['det_only']
    sum(losses['det_only'].values()).backward()
    assert all(p.grad is None for p in model.depth_head.parameters())
    assert all(p.grad is None for p in model.pose_net.parameters())
    assert grad_sum(model.bev_encoder) > 0 and grad_sum(model.backbone) > 0


def test_det_head_without_boxes_says_so(det_cfg, synthetic_infos):
    """A training batch from a pipeline that loads no boxes."""
    dataset = det_dataset(
        det_cfg, synthetic_infos, 'val', frame_ids=[0], history_frame=None)
    model = MODELS.build(
        tiny_model_cfg(tiny_det_head(det_cfg), train_depth=False))
    with pytest.raises(ValueError, match='LoadAnnotations3D'):
        model.train_step(
            pseudo_collate([dataset[0]]),
            OptimWrapper(torch.optim.SGD(model.parameters(), lr=0.1)))


# ----------------------------------------------------------------------
# prediction and NuScenesMetric
# ----------------------------------------------------------------------
def oracle_outputs(head, gts):
    """CenterHead outputs that encode the boxes ``gts`` exactly.

    The head's own target encoding (``get_targets``: Gaussian heatmaps,
    centre offset, height, log size, sin/cos yaw, velocity at each box's
    cell) written into dense maps; heatmap logits +10 at the box cells,
    -10 elsewhere.
    """
    heatmaps, boxes, inds, masks = head.get_targets(gts)
    outs = []
    for hm, box, ind, mask in zip(heatmaps, boxes, inds, masks):
        b, _, h, w = hm.shape
        dense = box.new_zeros(b, h * w, box.shape[-1])
        for i in range(b):
            dense[i, ind[i][mask[i].bool()]] = box[i][mask[i].bool()]
        dense = dense.transpose(1, 2).reshape(b, -1, h, w)
        outs.append([
            dict(
                heatmap=torch.where(hm >= 1, 10.0, -10.0),
                reg=dense[:, 0:2],
                height=dense[:, 2:3],
                dim=dense[:, 3:6],
                rot=dense[:, 6:8],
                vel=dense[:, 8:10])
        ])
    return tuple(outs)


@pytest.mark.parametrize('stride', [None, 2])
def test_gt_boxes_through_prediction_path_give_ap_one(det_cfg, synthetic_infos,
                                                      stride):
    """The glue loses nothing: predict -> NuScenesMetric gives AP 1, on
    the BEV's grid and on a det_neck's twice finer one."""
    dataset = det_dataset(det_cfg, synthetic_infos, 'val')
    neck = None if stride is None else det_neck(stride)
    model = tiny.build(tiny_model_cfg(tiny_det_head(det_cfg),
                                      det_neck=neck)).eval()
    head = model.det_head
    metric = METRICS.build(
        dict(
            det_cfg.val_evaluator[1],
            data_root=synthetic_infos['data_root'],
            ann_file=synthetic_infos['val']))
    metric.dataset_meta = dataset.metainfo
    assert dataset.metainfo['version'] == synthetic_infos['version']
    present = set()
    for i in range(len(dataset)):
        batch = pseudo_collate([dataset[i]])
        sample = batch['data_samples'][0]
        assert len(sample.gt_instances_3d) == 0  # no boxes loaded for test
        ann = sample.eval_ann_info
        labels = torch.as_tensor(ann['gt_labels_3d'])
        keep = labels >= 0
        gt = InstanceData(
            bboxes_3d=ann['gt_bboxes_3d'][keep], labels_3d=labels[keep])
        present |= set(gt.labels_3d.tolist())
        # well-posed: no two boxes of one task share a BEV cell
        _, _, inds, masks = head.get_targets([gt])
        for ind, mask in zip(inds, masks):
            cells = ind[0][mask[0].bool()].tolist()
            assert len(cells) == len(set(cells)), 'boxes share a cell'
        head.forward = lambda feats, gt=gt: oracle_outputs(head, [gt])
        with torch.no_grad():
            out = model.test_step(batch)
        assert out[0].pred_depth.depth.shape == (len(CAMS), *IMG_SIZE)
        assert len(out[0].pred_instances) == 0
        metric.process(batch, [o.to_dict() for o in out])
    result = metric.evaluate(len(dataset))
    classes = dataset.metainfo['classes']
    assert len(present) >= 2
    prefix = 'NuScenes metric/pred_instances_3d_NuScenes'
    for label in sorted(present):
        for dist in ('0.5', '1.0', '2.0', '4.0'):
            ap = result[f'{prefix}/{classes[label]}_AP_dist_{dist}']
            assert ap == pytest.approx(1.0, abs=1e-3), (classes[label], dist)
