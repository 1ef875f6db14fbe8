"""Every trainable parameter of every synthetic config gets a gradient.

DistributedDataParallel (without ``find_unused_parameters``, which costs
every step) stops a training at its second step when a parameter took no
part in the first backward: "Expected to have finished reduction in the
prior iteration", as a neck level that no encoder reads did to BEVDet and
BEVDet4D. One loss backward of each synthetic config on one sample of the
tiny world finds such parameters without starting processes; a parameter
frozen on purpose (``requires_grad`` False) is listed in ``FROZEN``.
"""
import copy

import pytest
from mmdet3d.registry import DATASETS, MODELS
from mmengine.dataset import pseudo_collate
from mmengine.registry import init_default_scope

import tiny

# swap-bev is a test-time control: BEVScope.loss refuses it (tested there)
CONFIGS = sorted(
    p.name for p in tiny.CONFIGS.glob('*synthetic*.py')
    if p.name != 'bevscope_bevformer_synthetic_swap-bev.py')
# the detection-only configs (control, overfit check, recipe) freeze what
# no loss of theirs reaches
FROZEN = {
    name: ['depth_head', 'pose_net']
    for name in CONFIGS if '_det-only_' in name
}
# motion_source='ego_pose': the recorded poses replace the pose net
FROZEN['bevscope_bevformer_synthetic_ego-pose.py'] = ['pose_net']
_batches = {}


def first_batch(dataset_cfg) -> dict:
    """The first training sample of a dataset config, collated (loaded
    once per distinct dataset config, a copy handed out)."""
    key = repr(dataset_cfg)
    if key not in _batches:
        _batches[key] = pseudo_collate([DATASETS.build(dataset_cfg)[0]])
    return copy.deepcopy(_batches[key])


def test_every_synthetic_config_is_checked():
    assert len(CONFIGS) >= 10 and set(FROZEN) <= set(CONFIGS)
    assert 'bevscope_bevformer_det-only_synthetic.py' in FROZEN
    for encoder in ('bevformer', 'bevformer-tiny', 'bevdet', 'bevdet4d',
                    'camera-only', 'bevformer_det', 'bevdet_det'):
        assert f'bevscope_{encoder}_synthetic.py' in CONFIGS, encoder


@pytest.mark.parametrize('name', CONFIGS)
def test_every_trainable_parameter_gets_a_gradient(name, synthetic_infos):
    init_default_scope('mmdet3d')
    cfg = tiny.synthetic_config(name, synthetic_infos)
    model = MODELS.build(cfg.model).train()
    data = model.data_preprocessor(
        first_batch(cfg.train_dataloader.dataset), True)
    loss, _ = model.parse_losses(model.loss(**data))
    loss.backward()
    missing = [
        n for n, p in model.named_parameters()
        if p.requires_grad and p.grad is None
    ]
    assert not missing, missing
    frozen = sorted({
        n.split('.')[0]
        for n, p in model.named_parameters() if not p.requires_grad
    })
    assert frozen == FROZEN.get(name, []), frozen
