"""Simulated foundation model: each corruption's statistics on hand-made maps."""
import dataclasses

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.synthetic.config import FMConfig
from shelfocc.synthetic.fm import corrupt_depth, corrupt_semantics, simulate_fm

CAR, ROAD, SIDEWALK, TERRAIN, VEG, MANMADE = (CLASS_TO_ID[c] for c in (
    'car', 'driveable_surface', 'sidewalk', 'terrain', 'vegetation', 'manmade'))
OFF = FMConfig(scale_sigma=0, rel_noise=0, flying_px=0, outlier_frac=0, sky_depth_range=None,
               sky_label_frac=0, bleed_px=0, confusion_frac=0, small_object_px=0, small_object_drop=0)


def only(**kw):
    return dataclasses.replace(OFF, **kw)


def _depth(h=60, w=100):
    d = np.tile(np.linspace(5.0, 40.0, h, dtype=np.float32)[:, None], (1, w))
    d[:10] = 0.0  # sky rows
    return d


def test_all_off_is_identity():
    d = _depth()
    sem = np.full(d.shape, ROAD, np.uint8)
    sem[:10] = 255
    ds, conf, ss = simulate_fm(d, sem, OFF, np.random.default_rng(0))
    np.testing.assert_array_equal(ds, d)
    np.testing.assert_array_equal(ss, sem)
    assert conf.shape == d.shape


def test_scale_bias_statistics():
    d = _depth()
    valid = d > 0
    scales = []
    for seed in range(300):
        ds, _, draws = corrupt_depth(d, only(scale_sigma=0.03), np.random.default_rng(seed))
        ratio = ds[valid] / d[valid]
        assert np.ptp(ratio) < 1e-5  # one scale per image
        scales.append(ratio.mean())
    assert np.mean(scales) == pytest.approx(1.0, abs=0.006)
    assert np.std(scales) == pytest.approx(0.03, rel=0.15)


def test_scale_survives_the_other_corruptions():
    d = _depth()
    valid = d > 0
    for seed in range(20):
        ds, _, draws = corrupt_depth(d, FMConfig(), np.random.default_rng(seed))
        med = np.median(ds[valid] / d[valid])
        assert med == pytest.approx(draws['scale'], rel=0.01)


def test_relative_noise_is_correlated():
    d = np.full((80, 120), 20.0, np.float32)
    ds, _, _ = corrupt_depth(d, only(rel_noise=0.04, noise_corr_px=6.0), np.random.default_rng(1))
    rel = ds / d - 1
    assert rel.std() == pytest.approx(0.04, rel=0.2)
    # neighbouring pixels are strongly correlated, far ones are not
    near = np.corrcoef(rel[:, :-1].ravel(), rel[:, 1:].ravel())[0, 1]
    far = np.corrcoef(rel[:, :-40].ravel(), rel[:, 40:].ravel())[0, 1]
    assert near > 0.9 and abs(far) < 0.3


def test_outlier_share():
    d = _depth()
    valid = d > 0
    cfg = only(outlier_frac=0.02, outlier_range=(1.0, 80.0))
    ds, _, draws = corrupt_depth(d, cfg, np.random.default_rng(2))
    changed = valid & (ds != d)
    assert changed.sum() / valid.sum() == pytest.approx(0.02, abs=0.001)
    assert (ds[changed] >= 1.0).all() and (ds[changed] <= 80.0).all()
    assert not draws['outlier_mask'][~valid].any()
    # with everything on, the drawn outlier mask has the same share
    _, _, draws = corrupt_depth(d, dataclasses.replace(FMConfig(), outlier_frac=0.02), np.random.default_rng(3))
    assert draws['outlier_mask'].sum() / valid.sum() == pytest.approx(0.02, abs=0.001)


def test_flying_pixels_at_a_depth_step():
    d = np.full((40, 60), 10.0, np.float32)
    d[:, 30:] = 30.0
    ds, conf, draws = corrupt_depth(d, only(flying_px=2, edge_ratio=1.25), np.random.default_rng(4))
    band = np.zeros_like(d, bool)
    band[:, 28:32] = True  # within 2 px of the step
    np.testing.assert_array_equal(draws['flying_mask'], band)
    assert ((ds[band] >= 10.0) & (ds[band] <= 30.0)).all()
    assert (np.abs(ds[band] - d[band]) > 0.5).mean() > 0.8  # blended, not the true depth
    np.testing.assert_array_equal(ds[~band], d[~band])
    assert conf[band].max() < conf[~band].min()


def test_sky_gets_large_bogus_depth():
    d = _depth()
    ds, conf, draws = corrupt_depth(d, only(sky_depth_range=(200.0, 1000.0)), np.random.default_rng(5))
    sky = d == 0
    assert 200.0 <= draws['sky_depth'] <= 1000.0
    assert (ds[sky] > 100.0).all() and (ds[sky] < 1500.0).all()
    np.testing.assert_array_equal(ds[~sky], d[~sky])
    assert conf[sky].max() < conf[~sky].min()


def test_label_bleeding_grows_objects():
    sem = np.full((50, 50), ROAD, np.uint8)
    sem[20:30, 20:30] = CAR
    out = corrupt_semantics(sem, only(bleed_px=2), np.random.default_rng(0))
    assert (out == CAR).sum() == 14 * 14  # 10 + 2 * 2 per side
    assert (out[18:32, 18:32] == CAR).all()


def test_confusion_between_similar_classes():
    sem = np.full((100, 100), SIDEWALK, np.uint8)
    sem[:, 50:] = TERRAIN
    out = corrupt_semantics(sem, only(confusion_frac=0.1), np.random.default_rng(6))
    swapped_sw = (out[:, :50] == ROAD).mean()
    swapped_te = (out[:, 50:] == VEG).mean()
    assert 0.04 < swapped_sw < 0.16 and 0.04 < swapped_te < 0.16
    assert set(np.unique(out[:, :50])) <= {SIDEWALK, ROAD}


def test_missing_small_objects():
    sem = np.full((100, 200), ROAD, np.uint8)
    for r in range(5, 95, 10):
        for c in range(5, 195, 10):
            sem[r:r + 3, c:c + 3] = CAR  # 171 tiny cars (9 px)
    sem[0:2, :] = ROAD
    out = corrupt_semantics(sem, only(small_object_px=20, small_object_drop=0.6), np.random.default_rng(7))
    kept = sum(int((out[r:r + 3, c:c + 3] == CAR).all()) for r in range(5, 95, 10) for c in range(5, 195, 10))
    assert kept / 171 == pytest.approx(0.4, abs=0.1)
    assert set(np.unique(out)) == {ROAD, CAR}  # dropped cars become the surrounding road
    sem2 = np.full((60, 60), ROAD, np.uint8)
    sem2[10:40, 10:40] = CAR
    out2 = corrupt_semantics(sem2, only(small_object_px=20, small_object_drop=1.0), np.random.default_rng(7))
    np.testing.assert_array_equal(out2, sem2)  # big objects are never dropped


def test_sky_labels_near_structures_get_their_depth():
    sem = np.full((80, 100), ROAD, np.uint8)
    sem[:40] = 255
    depth = np.where(sem == 255, 0.0, 30.0).astype(np.float32)
    ds, _, out = simulate_fm(depth, sem, only(sky_label_frac=0.1, sky_label_reach=12), np.random.default_rng(8))
    sky = sem == 255
    reach = sky.copy()
    reach[:28] = False  # the 12 sky rows next to the road
    labelled = sky & (out != 255)
    assert labelled.sum() / reach.sum() == pytest.approx(0.1, abs=0.02)
    assert not (labelled & ~reach).any()
    assert set(np.unique(out[labelled])) <= {MANMADE, VEG}
    np.testing.assert_array_equal(out[~sky], sem[~sky])
    np.testing.assert_allclose(ds[labelled], 30.0)  # the structure's depth, extended into the sky
    assert (ds[sky & ~labelled] == 0).all()


def test_deterministic_per_seed():
    d = _depth()
    sem = np.full(d.shape, ROAD, np.uint8)
    sem[:10] = 255
    sem[30:40, 30:50] = CAR
    a = simulate_fm(d, sem, FMConfig(), np.random.default_rng([1, 2, 3]))
    b = simulate_fm(d, sem, FMConfig(), np.random.default_rng([1, 2, 3]))
    c = simulate_fm(d, sem, FMConfig(), np.random.default_rng([1, 2, 4]))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_flying_pixels_towards_the_bogus_sky():
    d = np.full((40, 60), 20.0, np.float32)
    d[:20] = 0.0  # sky above an object at 20 m
    cfg = only(flying_px=2, sky_depth_range=(500.0, 500.0))
    ds, _, draws = corrupt_depth(d, cfg, np.random.default_rng(9))
    border = np.zeros_like(d, bool)
    border[20:22] = True  # object rows within 2 px of the sky
    np.testing.assert_array_equal(draws['flying_mask'], border)
    assert (ds[border] > 20.0).all() and (ds[border] < 550.0).all() and (ds[border] > 100).mean() > 0.5
    # without the bogus sky depth the same border stays put
    ds0, _, draws0 = corrupt_depth(d, only(flying_px=2), np.random.default_rng(9))
    assert not draws0['flying_mask'].any() and (ds0[d > 0] == 20.0).all()
