"""Tests of SurroundPoseNet: rigid outputs, pair order, joint mode, init."""
import pytest
import torch

from projects.bevscope.models.geometry import conjugate, pose_vec_to_mat
from projects.bevscope.models.pose_net import SurroundPoseNet

ENCODER = dict(
    type='mmdet.ResNet',
    depth=18,
    in_channels=6,
    base_channels=8,
    out_indices=(3, ),
    norm_eval=False)


def make_net(**kwargs) -> SurroundPoseNet:
    torch.manual_seed(0)
    cfg = dict(
        encoder=ENCODER,
        encoder_channels=64,
        dec_channels=16,
        output_scale=1.0)
    cfg.update(kwargs)
    return SurroundPoseNet(**cfg).eval()


def rig(n: int) -> torch.Tensor:
    """cam2ego of n cameras looking around the car, (1, n, 4, 4)."""
    yaw = torch.arange(n) * 2 * torch.pi / n
    axisangle = torch.stack([torch.zeros(n), torch.zeros(n), yaw], -1)
    trans = torch.stack([yaw.cos(), yaw.sin(), torch.full((n, ), 1.5)], -1)
    return pose_vec_to_mat(axisangle, trans)[None]


def images(b: int, n: int, seed: int) -> torch.Tensor:
    return torch.randn(
        b, n, 3, 64, 64, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize('pose_mode', ['per_camera', 'joint', 'rig'])
@pytest.mark.parametrize('b,n', [(1, 6), (2, 3)])
def test_outputs_are_rigid_motions(pose_mode, b, n):
    net = make_net(pose_mode=pose_mode)
    out = net(images(b, n, 0), images(b, n, 1), 1, rig(n).expand(b, n, 4, 4))
    motion = out['cam_T_cam']
    assert motion.shape == (b, n, 4, 4)
    rot = motion[..., :3, :3]
    eye = torch.eye(3).expand_as(rot)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-5)
    assert torch.allclose(torch.det(rot), torch.ones(b, n), atol=1e-5)
    assert torch.allclose(
        motion[..., 3, :],
        torch.tensor([0., 0., 0., 1.]).expand(b, n, 4),
        atol=1e-6)
    assert out['axisangle'].shape[1] == (1 if pose_mode == 'joint' else n)


def test_earlier_source_is_the_inverse_of_the_swapped_pair():
    net = make_net()
    a, b, cams = images(2, 3, 0), images(2, 3, 1), rig(3).expand(2, 3, 4, 4)
    before = net(a, b, -1, cams)['cam_T_cam']  # T_b_from_a, b earlier
    after = net(b, a, 1, cams)['cam_T_cam']  # T_a_from_b, a later
    assert torch.allclose(
        before @ after, torch.eye(4).expand(2, 3, 4, 4), atol=1e-5)
    # And the motion is not trivially the identity.
    assert (after - torch.eye(4)).abs().max() > 1e-3


def test_joint_mode_gives_one_ego_motion():
    cams = rig(4)
    tgt, src = images(1, 4, 0), images(1, 4, 1)
    for mode, agree in (('joint', True), ('per_camera', False)):
        motion = make_net(pose_mode=mode)(tgt, src, 1, cams)['cam_T_cam']
        ego = conjugate(motion, cams)  # E_i P_i E_i^-1: ego frame
        spread = (ego - ego.mean(dim=1, keepdim=True)).abs().max()
        assert (spread < 1e-5) == agree, (mode, spread)


def test_joint_mode_is_invariant_to_camera_order():
    """In float64: the mean over cameras sums them in another order,
    which float32 rounds differently; 1e-12 for float64's."""
    net = make_net(pose_mode='joint').double()
    cams = rig(3).double()
    tgt, src = images(1, 3, 0).double(), images(1, 3, 1).double()
    perm = torch.tensor([2, 0, 1])
    ref = net(tgt, src, 1, cams)['cam_T_cam']
    out = net(tgt[:, perm], src[:, perm], 1, cams[:, perm])['cam_T_cam']
    assert torch.allclose(out, ref[:, perm], rtol=0, atol=1e-12)


def test_output_scale_and_gradients():
    net = make_net(output_scale=0.0)
    cams = rig(2)
    out = net(images(1, 2, 0), images(1, 2, 1), -1, cams)['cam_T_cam']
    assert torch.allclose(out, torch.eye(4).expand(1, 2, 4, 4))
    net = make_net(output_scale=0.01).train()
    out = net(images(1, 2, 0), images(1, 2, 1), 1, cams)['cam_T_cam']
    out[..., :3, 3].sum().backward()
    for name in ('encoder.conv1.weight', 'encoder.layer4.1.conv2.weight',
                 'decoder.0.weight', 'decoder.6.weight'):
        grad = dict(net.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name


def test_pretrained_first_conv_is_repeated_and_halved(tmp_path):
    rgb = make_net(encoder=dict(ENCODER, in_channels=3)).encoder
    path = tmp_path / 'rgb.pth'
    torch.save(dict(state_dict=rgb.state_dict()), path)
    net = make_net(pretrained=str(path))
    net.init_weights()
    conv1 = net.encoder.conv1.weight
    assert conv1.shape[1] == 6
    assert torch.allclose(conv1[:, :3], rgb.conv1.weight / 2)
    assert torch.allclose(conv1[:, 3:], rgb.conv1.weight / 2)
    assert torch.equal(net.encoder.layer2[0].conv1.weight,
                       rgb.layer2[0].conv1.weight)


def test_bad_arguments():
    with pytest.raises(ValueError, match='pose_mode'):
        make_net(pose_mode='ego')
    with pytest.raises(ValueError, match='!= 0'):
        make_net()(images(1, 1, 0), images(1, 1, 1), 0, rig(1))


def test_translation_scale_scales_the_translation_alone():
    cams = rig(3)
    args = (images(1, 3, 0), images(1, 3, 1), 1, cams)
    ref = make_net(output_scale=0.01)(*args)
    big = make_net(output_scale=0.01, translation_scale=0.5)(*args)
    # the same raw output: rotation as before, translation x 50
    assert torch.equal(big['axisangle'], ref['axisangle'])
    assert torch.allclose(big['translation'], 50 * ref['translation'])
    assert torch.allclose(big['cam_T_cam'][..., :3, :3],
                          ref['cam_T_cam'][..., :3, :3])
    default = make_net(output_scale=0.01, translation_scale=None)(*args)
    assert torch.equal(default['translation'], ref['translation'])


def test_rig_mode_gives_one_ego_motion_from_every_camera():
    """The cameras agree in the ego frame; their mean is the mean of the
    per-camera mode's ego motions; every camera's estimate moves every
    camera's motion; float64 to 1e-12 (exact up to rounding)."""
    cams = rig(4).double()
    tgt, src = images(1, 4, 0).double(), images(1, 4, 1).double()
    per_cam = make_net(pose_mode='per_camera').double()
    ref = per_cam(tgt, src, 1, cams)['cam_T_cam']
    net = make_net(pose_mode='rig').double()
    out = net(tgt, src, 1, cams)
    motion = out['cam_T_cam']
    ego = conjugate(motion, cams)
    assert (ego - ego[:, :1]).abs().max() < 1e-12
    from projects.bevscope.models.geometry import mat_to_pose_vec
    rot, trans = mat_to_pose_vec(conjugate(ref, cams))
    mean = pose_vec_to_mat(rot.mean(1), trans.mean(1))
    assert torch.allclose(ego[:, 0], mean, rtol=0, atol=1e-12)
    # the same raw per-camera prediction as per_camera mode
    assert torch.equal(out['translation'],
                       per_cam(tgt, src, 1, cams)['translation'])
    assert (ego[:, 0] - conjugate(ref, cams)[:, 0]).abs().max() > 1e-3


def test_rig_average_keeps_agreeing_motions():
    from projects.bevscope.models.pose_net import rig_average
    cams = rig(5).double()
    ego = pose_vec_to_mat(
        torch.tensor([[0.01, -0.02, 0.05]]).double(),
        torch.tensor([[0.9, 0.1, -0.05]]).double())
    cam_motion = conjugate(ego[:, None].expand(1, 5, 4, 4),
                           torch.linalg.inv(cams))
    assert torch.allclose(
        rig_average(cam_motion, cams), cam_motion, rtol=0, atol=1e-12)
    # one camera's motion changes all of them, through the mean
    moved = cam_motion.clone().requires_grad_(True)
    rig_average(moved, cams)[:, 3].sum().backward()
    assert all(moved.grad[0, i].abs().sum() > 0 for i in range(5))


@pytest.mark.parametrize('scale, reach', [(1.0, True), (0.01, False)])
def test_metric_translation_is_reachable_in_a_short_budget(scale, reach):
    """Adam moves every weight by about the learning rate per step, so the
    raw output grows by a bounded amount per step: at Monodepth2's 0.01 a
    0.9 m motion (12 Hz sweeps at 11 m/s) needs raw values of 90 and is
    out of reach in 100 steps at the synthetic recipe's 3e-4; in metres
    (``translation_scale=1``) it is reached. The synthetic recipe's pose
    net measured |t| / true = 0.06 after 210 steps at 0.01 (docs/model.md).
    """
    net = make_net(output_scale=0.01, translation_scale=scale).train()
    optim = torch.optim.Adam(net.parameters(), lr=3e-4)
    cams = rig(2)
    tgt, src = images(1, 2, 0), images(1, 2, 1)
    goal = torch.tensor([0.0, 0.0, 0.9])
    for _ in range(100):
        t = net(tgt, src, 1, cams)['translation']
        loss = (t - goal).abs().sum()
        optim.zero_grad()
        loss.backward()
        optim.step()
    norm = float(net(tgt, src, 1, cams)['translation'][..., 2].mean())
    if reach:
        assert abs(norm - 0.9) < 0.2, norm
    else:
        assert norm < 0.1, norm
