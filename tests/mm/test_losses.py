"""Occupancy losses against naive references."""
import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')
import torch  # noqa: E402


def test_masked_ce_matches_naive(plugin):
    from shelfocc.mm.models.losses import ShelfOccCrossEntropyLoss
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(50, 4, generator=g)
    target = torch.randint(0, 4, (50,), generator=g)
    mask = torch.rand(50, generator=g) > 0.4
    w = [1.0, 2.0, 0.5, 3.0]
    got = ShelfOccCrossEntropyLoss(class_weight=w, loss_weight=2.0)(logits, target, mask)
    # naive: -log softmax at the target, weighted, over masked voxels, weighted mean
    num = den = 0.0
    for i in range(50):
        if mask[i]:
            p = np.exp(logits[i].numpy()) / np.exp(logits[i].numpy()).sum()
            num += -w[target[i]] * np.log(p[target[i]])
            den += w[target[i]]
    assert got.item() == pytest.approx(2.0 * num / den, rel=1e-5)
    s = ShelfOccCrossEntropyLoss(class_weight=w, reduction='sum')(logits, target, mask)
    assert s.item() == pytest.approx(num, rel=1e-5)
    empty = ShelfOccCrossEntropyLoss()(logits, target, torch.zeros(50, dtype=torch.bool))
    assert empty.item() == 0.0


def test_lovasz_hard_predictions_equal_jaccard(plugin):
    """For one-hot predictions the Lovasz-softmax equals mean over present classes of 1 - IoU."""
    from shelfocc.mm.models.losses.lovasz import lovasz_softmax_flat
    rng = np.random.default_rng(0)
    for _ in range(5):
        y = rng.integers(0, 3, 40)
        p = rng.integers(0, 3, 40)
        prob = torch.nn.functional.one_hot(torch.as_tensor(p), 3).double()
        got = lovasz_softmax_flat(prob, torch.as_tensor(y)).item()
        ious = []
        for c in np.unique(y):
            inter = np.sum((y == c) & (p == c))
            union = np.sum((y == c) | (p == c))
            ious.append(1 - inter / union)
        assert got == pytest.approx(np.mean(ious), abs=1e-9)


def test_lovasz_extension_brute_force(plugin):
    """Soft case: the Lovasz extension as the expectation over thresholds of the set function."""
    from shelfocc.mm.models.losses.lovasz import lovasz_softmax_flat
    rng = np.random.default_rng(1)
    y = np.array([0, 0, 1, 0, 1, 1])
    pc = rng.random(6)
    prob = torch.as_tensor(np.stack([1 - pc, pc], 1))
    fg = (y == 1).astype(float)
    err = np.abs(fg - pc)

    def jaccard_loss(mis):            # mis: set of mispredicted voxels (bool vector)
        g = fg.astype(bool)
        pred_fg = np.where(mis, ~g, g)
        return 1 - np.sum(pred_fg & g) / max(np.sum(pred_fg | g), 1)
    # Lovasz extension: integral over t of Delta({i: err_i >= t}) dt, t in [0, 1]
    ts = np.sort(np.concatenate([[0.0], err, [1.0]]))
    ext1 = sum((ts[k + 1] - ts[k]) * jaccard_loss(err > ts[k]) for k in range(len(ts) - 1))
    fg0 = (y == 0).astype(float)
    err0 = np.abs(fg0 - (1 - pc))

    def jaccard_loss0(mis):
        g = fg0.astype(bool)
        pred_fg = np.where(mis, ~g, g)
        return 1 - np.sum(pred_fg & g) / max(np.sum(pred_fg | g), 1)
    ts0 = np.sort(np.concatenate([[0.0], err0, [1.0]]))
    ext0 = sum((ts0[k + 1] - ts0[k]) * jaccard_loss0(err0 > ts0[k]) for k in range(len(ts0) - 1))
    got = lovasz_softmax_flat(prob, torch.as_tensor(y)).item()
    assert got == pytest.approx((ext0 + ext1) / 2, abs=1e-9)


def test_scene_class_affinity_naive(plugin):
    from shelfocc.mm.models.losses import ShelfOccSceneClassAffinityLoss
    g = torch.Generator().manual_seed(3)
    logits = torch.randn(30, 3, generator=g, dtype=torch.float64)
    target = torch.tensor([0, 1, 2] * 10)
    mask = torch.ones(30, dtype=torch.bool)
    mask[:6] = False
    prob = torch.softmax(logits, 1).numpy()[6:]
    t = target.numpy()[6:]

    def terms(p, tt):
        prec = (p * tt).sum() / p.sum()
        rec = (p * tt).sum() / tt.sum()
        spec = ((1 - p) * (1 - tt)).sum() / (1 - tt).sum()
        return -np.log(prec) - np.log(rec) - np.log(spec)
    geo = ShelfOccSceneClassAffinityLoss('geo', free_index=2)(logits, target, mask).item()
    assert geo == pytest.approx(terms(1 - prob[:, 2], (t != 2).astype(float)), rel=1e-9)
    sem = ShelfOccSceneClassAffinityLoss('sem', free_index=2)(logits, target, mask).item()
    assert sem == pytest.approx(np.mean([terms(prob[:, c], (t == c).astype(float))
                                         for c in range(3)]), rel=1e-9)
    with pytest.raises(ValueError):
        ShelfOccSceneClassAffinityLoss('both')


def test_losses_have_gradients(plugin):
    from mmdet3d.registry import MODELS
    logits = torch.randn(20, 18, requires_grad=True)
    target = torch.randint(0, 18, (20,))
    for cfg in (dict(type='ShelfOccCrossEntropyLoss'), dict(type='ShelfOccLovaszLoss'),
                dict(type='ShelfOccSceneClassAffinityLoss', mode='geo'),
                dict(type='ShelfOccSceneClassAffinityLoss', mode='sem')):
        loss = MODELS.build(cfg)(logits, target, torch.ones(20, dtype=torch.bool))
        grad, = torch.autograd.grad(loss, logits)
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0
