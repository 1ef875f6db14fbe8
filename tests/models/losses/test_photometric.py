"""Properties of the photometric losses."""
import pytest
import torch
import torch.nn.functional as F

from projects.bevscope.models.geometry import pose_vec_to_mat, warp
from projects.bevscope.models.losses import (SSIM, AdaptivePhotometricLoss,
                                             PhotometricLoss)


def reference_ssim(x, y, c1=0.01**2, c2=0.03**2):
    """SSIM from explicit 3x3 windows (unfold), an independent reference."""
    b, c, h, w = x.shape

    def windows(img):
        padded = F.pad(img, (1, 1, 1, 1), mode='reflect')
        return F.unfold(padded, 3).reshape(b, c, 9, h, w)

    wx, wy = windows(x), windows(y)
    mu_x, mu_y = wx.mean(2), wy.mean(2)
    var_x = ((wx - mu_x[:, :, None])**2).mean(2)
    var_y = ((wy - mu_y[:, :, None])**2).mean(2)
    cov = ((wx - mu_x[:, :, None]) * (wy - mu_y[:, :, None])).mean(2)
    return ((2 * mu_x * mu_y + c1) * (2 * cov + c2) /
            ((mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2)))


def smooth_image(b, h, w, seed=0):
    """(B, 3, H, W) smooth random texture in [0, 1] (low frequencies)."""
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(b, 3, h // 4 + 1, w // 4 + 1, generator=g)
    return F.interpolate(
        coarse, size=(h, w), mode='bicubic', align_corners=False).clamp(0, 1)


def test_ssim_matches_windowed_reference():
    """Two formulations in float64 (float32 is held to float64 in
    test_ssim_fast.py): 1e-12."""
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 3, 7, 9, generator=g, dtype=torch.float64)
    y = 0.5 * x + 0.5 * torch.rand(
        2, 3, 7, 9, generator=g, dtype=torch.float64)
    ours = SSIM()(x, y)
    assert torch.allclose(ours, reference_ssim(x, y), rtol=0, atol=1e-12)
    assert torch.allclose(SSIM()(x, x), torch.ones_like(x), rtol=0, atol=1e-12)
    # Broadcasting over a source axis, as the losses use it.
    stacked = SSIM()(torch.stack([x, y], 1), x.unsqueeze(1))
    assert torch.allclose(
        stacked[:, 1], reference_ssim(y, x), rtol=0, atol=1e-12)


def reference_pe(a, b, alpha=0.85):
    """alpha (1 - SSIM) / 2 + (1 - alpha) |a - b|, channel mean, (B, 1, H, W).
    """
    dssim = (1 - reference_ssim(a, b)) / 2
    pe = alpha * dssim + (1 - alpha) * (a - b).abs()
    return pe.mean(1, keepdim=True)


@pytest.mark.parametrize('alpha', [None, 0.3])
def test_error_is_pinned_to_the_formula(alpha):
    """pe = 0.85 (1 - SSIM) / 2 + 0.15 L1 exactly (alpha=None: the default),
    not just its orderings."""
    g = torch.Generator().manual_seed(5)
    target = torch.rand(2, 3, 12, 16, generator=g, dtype=torch.float64)
    warped = (
        0.6 * target.unsqueeze(1) +
        0.4 * torch.rand(2, 2, 3, 12, 16, generator=g, dtype=torch.float64))
    kwargs = {} if alpha is None else dict(alpha=alpha)
    alpha = 0.85 if alpha is None else alpha
    loss = PhotometricLoss(automask=False, **kwargs)
    err = loss.error(warped, target)['pe']
    expected = torch.stack(
        [reference_pe(warped[:, s], target, alpha) for s in range(2)], 1)
    assert torch.allclose(err, expected, atol=1e-10)
    # the loss is the mean of the per-pixel minimum of exactly that
    assert torch.allclose(
        loss(target, warped), expected.min(1).values.mean(), atol=1e-10)
    # SSIM and L1 terms differ enough here that swapping their weights
    # (alpha -> 1 - alpha) is far off
    swapped = torch.stack(
        [reference_pe(warped[:, s], target, 1 - alpha) for s in range(2)], 1)
    assert (swapped - expected).abs().mean() > 0.01


def test_identical_is_zero_and_grows_with_shift():
    img = smooth_image(2, 32, 48)
    loss = PhotometricLoss(automask=False)
    losses = []
    for shift in (0, 1, 3):
        shifted = torch.roll(img, shift, dims=-1)
        losses.append(loss(img, shifted.unsqueeze(1)).item())
    assert losses[0] < 1e-6
    assert 1e-3 < losses[1] < losses[2]


def test_loss_weight_scales():
    img = smooth_image(1, 16, 16)
    shifted = torch.roll(img, 2, dims=-1).unsqueeze(1)
    plain = PhotometricLoss()(img, shifted)
    assert torch.allclose(  # the weight: one rounding of the same value
        PhotometricLoss(loss_weight=3.0)(img, shifted), 3 * plain)


def test_minimum_picks_better_source():
    target = smooth_image(1, 32, 32, seed=0)
    other = smooth_image(1, 32, 32, seed=1)
    top = torch.zeros(1, 1, 32, 32, dtype=torch.bool)
    top[..., :16, :] = True
    src0 = torch.where(top, target, other)  # right on the top half
    src1 = torch.where(top, other, target)  # right on the bottom half
    loss = PhotometricLoss(automask=False)
    both, maps = loss(target, torch.stack([src0, src1], 1), return_map=True)
    index = maps['index'][0, 0]
    assert (index[:14] == 0).all() and (index[18:] == 1).all()
    assert both < 0.1 * loss(target, src0.unsqueeze(1))
    assert both < 0.1 * loss(target, src1.unsqueeze(1))


def test_invalid_pixels_never_win_and_are_not_counted():
    torch.manual_seed(0)
    target = smooth_image(1, 24, 24, seed=0)
    noisy = (target + 0.2 * torch.randn(1, 3, 24, 24)).clamp(0, 1)
    warped = torch.stack([target, noisy], 1)
    valid = torch.ones(1, 2, 1, 24, 24, dtype=torch.bool)
    valid[:, 0, :, :12] = False  # the perfect source is invalid on top
    loss = PhotometricLoss(automask=False)
    value, maps = loss(target, warped, valid, return_map=True)
    assert (maps['index'][0, 0, :12] == 1).all()
    # No valid source at all on the top half: not counted.
    valid[:, 1, :, :12] = False
    value, maps = loss(target, warped, valid, return_map=True)
    assert not maps['counted'][..., :12, :].any()
    scrambled = warped.clone()
    # Rows above 11 are outside every counted pixel's 3x3 SSIM window.
    scrambled[..., :11, :] = torch.rand_like(scrambled[..., :11, :])
    assert torch.allclose(loss(target, scrambled, valid), value)
    bottom = maps['loss'][..., 12:, :]
    assert torch.allclose(value, bottom.mean())


def test_automask_ignores_pixels_that_match_without_warping():
    target = smooth_image(1, 32, 32, seed=0)
    left = torch.zeros(1, 1, 32, 32, dtype=torch.bool)
    left[..., :16] = True
    # Unwarped source: identical on the left (static), unrelated elsewhere.
    identity = torch.where(left, target, smooth_image(1, 32, 32, seed=1))
    # A poor warp: noise everywhere, but closer than identity on the right.
    noise = 0.1 * torch.randn(
        1, 3, 32, 32, generator=torch.Generator().manual_seed(2))
    warped = (target + noise).unsqueeze(1).requires_grad_()
    loss = PhotometricLoss(automask=True)
    value, maps = loss(
        target, warped, identity=identity.unsqueeze(1), return_map=True)
    automask = maps['automask'][0, 0]
    assert not automask[:, :15].any()
    assert automask[:, 17:].float().mean() > 0.9
    value.backward()
    grad = warped.grad[0, 0].abs().sum(0)
    assert (grad[:, :14] == 0).all() and (grad[:, 18:] > 0).all()
    # Without automasking the bad warp on the left counts.
    assert PhotometricLoss(automask=False)(target, warped) > value


def test_ties_go_to_the_unwarped_source():
    target = smooth_image(1, 16, 16, seed=0)
    source = smooth_image(1, 16, 16, seed=1).unsqueeze(1)
    warped = source.clone().requires_grad_()
    value, maps = PhotometricLoss()(
        target, warped, identity=source, return_map=True)
    assert not maps['automask'].any()
    assert (maps['index'] == 0).all()
    value.backward()
    assert (warped.grad == 0).all()


def test_multi_scale_is_mean_of_scales():
    target = smooth_image(1, 16, 16)
    scales = [torch.roll(target, s, -1).unsqueeze(1) for s in (1, 2, 4)]
    loss = PhotometricLoss(automask=False)
    expected = torch.stack([loss(target, s) for s in scales]).mean()
    value, maps = loss(target, scales, return_map=True)
    assert torch.allclose(value, expected)
    assert len(maps['loss']) == 3


def test_empty_mask_gives_zero_loss_and_zero_grad():
    torch.manual_seed(0)
    target = smooth_image(2, 16, 16)
    warped = torch.rand(2, 2, 3, 16, 16, requires_grad=True)
    valid = torch.zeros(2, 2, 1, 16, 16, dtype=torch.bool)
    for loss in (PhotometricLoss(), AdaptivePhotometricLoss(automask=False)):
        kwargs = {}
        if isinstance(loss, AdaptivePhotometricLoss):
            kwargs['identity'] = warped.detach()
        value = loss(target, [warped, warped], [valid, valid], **kwargs)
        value.backward()
        assert value.item() == 0
        assert torch.isfinite(warped.grad).all()
        assert (warped.grad == 0).all()
        warped.grad = None


def test_gradients_flow_to_depth_and_pose():
    b, h, w = 2, 24, 32
    src = smooth_image(b, h, w, seed=3)
    K = torch.eye(4).repeat(b, 1, 1)
    K[:, 0, 0] = K[:, 1, 1] = 20.0
    K[:, 0, 2], K[:, 1, 2] = (w - 1) / 2, (h - 1) / 2
    depth = torch.full((b, 1, h, w), 5.0, requires_grad=True)
    axisangle = torch.full((b, 3), 0.01, requires_grad=True)
    translation = torch.full((b, 3), 0.1, requires_grad=True)
    target = torch.roll(src, 1, -1)
    for loss in (PhotometricLoss(automask=False),
                 AdaptivePhotometricLoss(automask=False)):
        T = pose_vec_to_mat(axisangle, translation)
        out = warp(src, depth, K, K, T)
        value = loss(
            target, out['img'].unsqueeze(1), out['valid'][:, None],
            **({} if type(loss) is PhotometricLoss else dict(
                identity=src.unsqueeze(1))))
        grads = torch.autograd.grad(value, [depth, axisangle, translation])
        for g in grads:
            assert torch.isfinite(g).all() and g.abs().sum() > 0


@pytest.mark.parametrize('weight', ['one_minus_ssim', 'ssim'])
def test_adaptive_weight_is_ssim_of_the_same_cameras_best_frame(weight):
    """Eq. 7: S between the target and the same camera's adjacent frame.

    Two adjacent frames (their warps and unwarped copies) and a neighbour
    camera's view (frame -1) compete; the weight of every pixel, whoever
    wins it, is the SSIM of the raw target and the adjacent frame whose
    candidates match best, never the SSIM against the other camera.
    """
    # float64: the reference computes variances in two passes.
    target = smooth_image(1, 24, 24, seed=0).double()
    adjacent = torch.stack([
        0.6 * target + 0.4 * smooth_image(1, 24, 24, seed=s).double()
        for s in (1, 2)
    ], 1)
    g = torch.Generator().manual_seed(4)
    noise = 0.05 * torch.randn(1, 3, 3, 24, 24, generator=g).double()
    warped = target.unsqueeze(1) + noise
    # the neighbour's view matches best on the top half
    top = torch.zeros(1, 1, 24, 24, dtype=torch.bool)
    top[..., :12, :] = True
    warped[:, 2] = torch.where(top, target, warped[:, 2])
    loss = AdaptivePhotometricLoss(weight=weight)
    value, maps = loss(
        target,
        warped,
        identity=adjacent,
        source_frames=[0, 1, -1],
        return_map=True)
    index = maps['index'][0, 0]
    assert (index[1:11] == 4).all()  # the neighbour wins the top
    assert all((index == k).any() for k in range(4))
    # the same camera's best frame: its warp or its unwarped copy
    pe = [reference_pe(x, target) for x in warped.unbind(1)]
    pe_id = [reference_pe(x, target) for x in adjacent.unbind(1)]
    per_frame = torch.stack([torch.minimum(pe[k], pe_id[k]) for k in range(2)])
    best = per_frame.argmin(0)[0, 0]
    assert (best == 0).any() and (best == 1).any()
    sim = torch.stack([
        reference_ssim(adjacent[:, k], target).mean(1)[0] for k in range(2)
    ]).clamp(0, 1).gather(0, best[None])[0]
    expected = 1 - sim if weight == 'one_minus_ssim' else sim
    assert torch.allclose(maps['weight'][0, 0], expected, atol=1e-8)
    # not the SSIM against the neighbour camera's image
    other = reference_ssim(warped[:, 2], target).mean(1)[0, 1:11].clamp(0, 1)
    other = 1 - other if weight == 'one_minus_ssim' else other
    assert (maps['weight'][0, 0, 1:11] - other).abs().mean() > 0.2
    _, plain = PhotometricLoss()(
        target, warped, identity=adjacent, return_map=True)
    assert torch.equal(plain['index'], maps['index'])
    assert torch.allclose(value, (plain['loss'] * expected).mean())


def test_adaptive_weight_without_automask_and_invalid_warps():
    """Without automasking only the warps choose the frame; where no warp
    of the camera is valid, the adjacent frame that looks most alike."""
    target = smooth_image(1, 16, 16, seed=0).double()
    adjacent = torch.stack([
        0.5 * target + 0.5 * smooth_image(1, 16, 16, seed=s).double()
        for s in (1, 2)
    ], 1)
    # frame 0's warp is perfect where valid
    warped = torch.stack([target, adjacent[:, 0]], 1)
    valid = torch.ones(1, 2, 1, 16, 16, dtype=torch.bool)
    valid[..., :8, :] = False  # no valid warp on the top half
    loss = AdaptivePhotometricLoss(automask=False, weight='one_minus_ssim')
    _, maps = loss(target, warped, valid, identity=adjacent, return_map=True)
    sim = torch.stack([
        reference_ssim(adjacent[:, k], target).mean(1)[0] for k in range(2)
    ]).clamp(0, 1)
    alike = reference_pe(adjacent[:, 0],
                         target) < reference_pe(adjacent[:, 1], target)
    assert alike.any() and not alike.all()
    fallback = torch.where(alike[0, 0], sim[0], sim[1])
    weight = maps['weight'][0, 0]
    assert torch.allclose(weight[8:], 1 - sim[0][8:], atol=1e-8)
    assert torch.allclose(weight[:8], 1 - fallback[:8], atol=1e-8)
    assert not maps['counted'][..., :8, :].any()


@pytest.mark.parametrize('weight', ['one_minus_ssim', 'ssim'])
def test_adaptive_weight_on_static_identical_regions(weight):
    """The left half of the adjacent frame equals the target (S = 1 there).
    Eq. 7's ``1 - S`` leaves nothing of those pixels; the default ``S``
    (the paper's aim) keeps their plain loss and weighs the changed right
    half less."""
    torch.manual_seed(0)
    target = smooth_image(1, 32, 32, seed=0)
    left = torch.zeros(1, 1, 32, 32, dtype=torch.bool)
    left[..., :16] = True
    raw = torch.where(left, target, smooth_image(1, 32, 32, seed=1))
    warped = (target + 0.1 * torch.randn(1, 3, 32, 32)).unsqueeze(1)
    _, ada = AdaptivePhotometricLoss(
        automask=False, weight=weight)(
            target, warped, identity=raw.unsqueeze(1), return_map=True)
    _, plain = PhotometricLoss(automask=False)(target, warped, return_map=True)
    assert (plain['loss'][..., :15] > 0).all()
    if weight == 'one_minus_ssim':
        assert (ada['loss'][..., :15] == 0).all()
        assert (ada['loss'][..., 17:] > 0).all()
    else:
        # SSIM of identical windows is 1 up to float32 rounding of its terms
        assert torch.allclose(
            ada['loss'][..., :15], plain['loss'][..., :15], rtol=1e-5)
        assert (ada['loss'][..., 17:] < plain['loss'][..., 17:]).all()


def test_default_weight_is_s():
    assert AdaptivePhotometricLoss().weight == 'ssim'


def test_adaptive_bad_arguments():
    with pytest.raises(ValueError, match='weight'):
        AdaptivePhotometricLoss(weight='inverse')
    with pytest.raises(ValueError, match='alpha'):
        PhotometricLoss(alpha=1.5)
    img = torch.rand(1, 3, 8, 8)
    with pytest.raises(ValueError, match='identity'):
        AdaptivePhotometricLoss()(img, img[:, None])
    two = torch.stack([img, img], 1)
    with pytest.raises(ValueError, match='give source_frames'):
        AdaptivePhotometricLoss()(img, two, identity=img[:, None])
    for frames in ([0], [0, 1], [0, -2]):
        with pytest.raises(ValueError, match='source_frames'):
            AdaptivePhotometricLoss()(
                img, two, identity=img[:, None], source_frames=frames)
    with pytest.raises(ValueError, match='identity must be'):
        AdaptivePhotometricLoss(automask=False)(
            img, two, identity=img[:, :, None], source_frames=[0, -1])
    with pytest.raises(ValueError, match='warped'):
        PhotometricLoss()(img, img)


def test_float32_and_autocast_bfloat16():
    target = smooth_image(2, 16, 24)
    warped = [
        torch.roll(target, s, -1).unsqueeze(1).repeat(1, 2, 1, 1, 1)
        for s in (1, 2)
    ]
    identity = torch.roll(target, 3, -1).unsqueeze(1)
    for loss in (PhotometricLoss(), AdaptivePhotometricLoss()):
        kwargs = dict(identity=identity)
        if isinstance(loss, AdaptivePhotometricLoss):
            kwargs['source_frames'] = [0, -1]
        ref = loss(target, warped, **kwargs)
        bf16 = dict(kwargs, identity=identity.bfloat16())
        with torch.autocast('cpu', dtype=torch.bfloat16):
            out = loss(target.bfloat16(), [w.bfloat16() for w in warped],
                       **bf16)
        assert ref.dtype == out.dtype == torch.float32
        assert torch.isfinite(out)
        assert torch.allclose(out, ref, rtol=0.05)


@pytest.mark.parametrize('automask', [True, False])
def test_adaptive_weight_frame_choice_equals_argmin_with_ties(automask):
    """The frame whose S weights a pixel is argmin's: the first of least
    error, ties included (errors drawn from a few levels, so that frames
    tie often while their SSIMs differ), against an argmin + gather
    reference."""
    g = torch.Generator().manual_seed(7)
    b, s_t, h, w = 2, 3, 9, 11
    frames = torch.tensor([0, 2, -1, 1, 0])  # two warps of frame 0
    pe = torch.randint(0, 3, (b, 5, 1, h, w), generator=g).double()
    valid = torch.rand(b, 5, 1, h, w, generator=g) > 0.2
    adj = dict(
        pe=torch.randint(0, 3, (b, s_t, 1, h, w), generator=g).double(),
        ssim=torch.rand(b, s_t, 1, h, w, generator=g).double() * 1.2 - 0.1)
    loss = AdaptivePhotometricLoss(automask=automask, weight='one_minus_ssim')
    got = loss.pixel_weight(pe, valid, adj, frames)

    masked = pe.masked_fill(~valid, float('inf'))
    best = torch.full_like(adj['pe'], float('inf'))
    for k, f in enumerate(frames.tolist()):
        if f >= 0:
            best[:, f] = torch.minimum(best[:, f], masked[:, k])
    if automask:
        best = torch.minimum(best, adj['pe'])
    none = torch.isinf(best).all(1, keepdim=True)
    best = torch.where(none, adj['pe'], best)
    frame = best.argmin(1, keepdim=True)
    ties = (best == best.min(1, keepdim=True).values).sum(1) > 1
    assert ties.float().mean() > 0.2  # ties are common here
    expected = 1 - adj['ssim'].gather(1, frame).squeeze(1).clamp(0, 1)
    assert torch.equal(got, expected)


def test_ssim_with_precomputed_target_stats_is_identical():
    """A target's statistics computed once (``SSIM.stats``) give the very
    same SSIM and gradient as computing them per call."""
    g = torch.Generator().manual_seed(11)
    x = torch.rand(2, 3, 3, 14, 17, generator=g, requires_grad=True)
    y = torch.rand(2, 1, 3, 14, 17, generator=g)
    ssim = SSIM()
    plain = ssim(x, y)
    cached = ssim(x, y, SSIM.stats(y))
    assert torch.equal(plain, cached)
    weights = torch.randn(plain.shape, generator=g)
    grad, = torch.autograd.grad((plain * weights).sum(), x)
    grad_cached, = torch.autograd.grad((cached * weights).sum(), x)
    assert torch.equal(grad, grad_cached)
    with torch.no_grad():
        assert torch.equal(ssim(x, y, SSIM.stats(y)), plain)
    with pytest.raises(ValueError, match='y requires grad'):
        ssim(x, y.requires_grad_(), SSIM.stats(y))


class _WholeImage(PhotometricLoss):
    """The loss computing every source on the whole image (no bands)."""

    def warped_error(self, warped, target, valid=None, target_stats=None):
        return super().warped_error(
            warped, target, valid, target_stats, max_share=0.0)


@pytest.mark.parametrize('automask', [True, False])
def test_error_on_the_valid_bands_equals_the_whole_image(automask):
    """Sources valid only in bands of columns (a neighbour's overlap; at
    the left border, the right border and inside) are scored on the band:
    the same loss, per-pixel maps and gradients as on the whole image."""
    g = torch.Generator().manual_seed(2)
    b, s, h, w = 2, 3, 10, 40
    target = torch.rand(b, 3, h, w, generator=g, dtype=torch.float64)
    warped = torch.rand(b, s, 3, h, w, generator=g, dtype=torch.float64)
    identity = torch.rand(b, 2, 3, h, w, generator=g, dtype=torch.float64)
    valid = torch.zeros(b, s, 1, h, w, dtype=torch.bool)
    valid[:, 0, ..., :9] = True  # left border
    valid[1, 1, ..., 31:] = True  # right border in one sample and
    valid[0, 1, ..., 2:5] = True  # near the left one in the other
    valid[0, 2, ..., 14:20] = True  # inside
    valid &= torch.rand(b, s, 1, h, w, generator=g) > 0.3
    results = []
    for loss in (PhotometricLoss(automask=automask),
                 _WholeImage(automask=automask)):
        x = warped.clone().requires_grad_()
        value, maps = loss(
            target, [x, x * 0.9], [valid, valid],
            identity=identity,
            return_map=True)
        grad, = torch.autograd.grad(value, x)
        results.append((value, maps, grad))
    (value, maps, grad), (ref_value, ref_maps, ref_grad) = results
    torch.testing.assert_close(value, ref_value, rtol=1e-12, atol=0)
    torch.testing.assert_close(grad, ref_grad, rtol=1e-10, atol=1e-14)
    assert grad.abs().sum() > 0
    for key in ('loss', 'index', 'counted', 'automask'):
        for got, want in zip(maps[key], ref_maps[key]):
            torch.testing.assert_close(got, want, rtol=1e-12, atol=0)
    # the bands are narrower than the image, so the band path ran
    pe = PhotometricLoss().warped_error(warped, target, valid)
    whole = PhotometricLoss().error(warped, target)['pe']
    torch.testing.assert_close(pe[valid], whole[valid], rtol=1e-12, atol=0)
    assert (pe[~valid.expand_as(pe)] != whole[~valid]).any()
