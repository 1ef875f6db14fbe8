"""LossDigitsLogProcessor prints small loss terms so that they can move."""
from unittest.mock import MagicMock

import pytest
from mmdet3d.registry import LOG_PROCESSORS
from mmengine.logging import MessageHub


def fake_runner(values):
    hub = MessageHub.get_instance('test_loss_digits')
    for name, value in values.items():
        hub.update_scalar(f'train/{name}', value)
    runner = MagicMock()
    runner.message_hub = hub
    runner.iter, runner.epoch, runner.max_epochs = 4, 0, 5
    runner.train_dataloader = [None] * 10
    runner.message_hub.runtime_info.pop('eta', None)
    return runner


@pytest.mark.parametrize('hierarchy', [False, True])
def test_loss_terms_in_significant_digits(hierarchy):
    values = dict(
        lr=3e-4,
        loss=0.0375,
        loss_photometric=0.0374,
        loss_smooth=2.2627e-05,
        loss_pose=2.4827e-07,
        grad_norm=0.00012)
    processor = LOG_PROCESSORS.build(
        dict(
            type='LossDigitsLogProcessor',
            window_size=1,
            log_with_hierarchy=hierarchy))
    tag, line = processor.get_log_after_iter(fake_runner(values), 3, 'train')
    assert 'loss: 0.0375 ' in line + ' '
    assert 'loss_photometric: 0.0374' in line
    assert 'loss_smooth: 2.263e-05' in line
    assert 'loss_pose: 2.483e-07' in line
    # everything else as mmengine prints it
    assert 'grad_norm: 0.0001' in line and 'lr: 3.0000e-04' in line
    # the backends still get full floats
    key = 'train/loss_pose' if hierarchy else 'loss_pose'
    assert tag[key] == pytest.approx(2.4827e-07)


def test_a_name_inside_another_is_left_alone():
    processor = LOG_PROCESSORS.build(dict(type='LossDigitsLogProcessor'))
    line = 'lr: 1e-4  depth_loss: 0.0000  loss: 0.0000'
    out = processor.significant_losses(
        dict(loss=1e-5, depth_loss=2e-6), line, 'train')
    assert out == 'lr: 1e-4  depth_loss: 2e-06  loss: 1e-05'
