"""Robustness suite, fast subset: the noise profiles are valid, each changes the error it names
(measured on rendered maps against the clean render), and a tiny sequence run of full vs naive
on two profiles stays above floors."""
import dataclasses
import os

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID, IGNORE
from shelfocc.runs import run_labels
from shelfocc.synthetic.config import FMConfig, SyntheticConfig, fm_from_dict
from shelfocc.synthetic.fm import corrupt_depth, corrupt_semantics, simulate_fm
from shelfocc.synthetic.profiles import (
    FM_PROFILES,
    LAYOUTS,
    at_map_size,
    fm_profile,
    layout_config,
    validate_all,
    validate_fm,
)

CAR, TRUCK, SIDEWALK, TERRAIN, ROAD = (CLASS_TO_ID[c] for c in ('car', 'truck', 'sidewalk', 'terrain',
                                                                 'driveable_surface'))
OLD_FM_KEYS = {'scale_sigma', 'rel_noise', 'noise_corr_px', 'flying_px', 'edge_ratio', 'outlier_frac',
               'outlier_range', 'sky_depth_range', 'sky_label_frac', 'sky_label_reach', 'bleed_px',
               'confusion_frac', 'small_object_px', 'small_object_drop'}
MAP_HW = (112, 200)


# ---------------------------------------------------------------- definitions

def test_profiles_and_layouts_are_valid():
    validate_all()
    assert len(FM_PROFILES) >= 7 and len(LAYOUTS) >= 2
    for name in ('clean', 'mild', 'default', 'scale_bias', 'range_noise', 'flying_outliers', 'weak_segmenter'):
        assert name in FM_PROFILES
    assert fm_profile('default') == FMConfig()  # today's profile, exactly
    assert 0.04 <= fm_profile('scale_bias').scale_sigma <= 0.05
    assert layout_config('default') == SyntheticConfig()
    seeds = {layout_config(n).seed for n in LAYOUTS}
    assert len(seeds) >= 2


def test_bad_profiles_are_refused():
    with pytest.raises(KeyError, match='unknown FM profile'):
        fm_profile('nope')
    with pytest.raises(KeyError, match='scale_sigmaa'):
        fm_from_dict({'scale_sigmaa': 0.1})
    for bad, match in ((dict(scale_sigma=-0.1), 'scale_sigma'), (dict(outlier_frac=1.5), 'outlier_frac'),
                       (dict(flying_px=1.5), 'flying_px'), (dict(edge_ratio=1.0), 'edge_ratio'),
                       (dict(outlier_range=(5, 1)), 'outlier_range'), (dict(range_noise=0.5), 'range_noise'),
                       (dict(region_confusion_pairs=(('car', 'lorry'),)), 'lorry'),
                       (dict(region_confusion_pairs=(('car', 'car'),)), 'itself'),
                       (dict(region_confusion_pairs=(('car', 'truck'), ('car', 'bus'))), 'two pairs')):
        with pytest.raises(ValueError, match=match):
            validate_fm(dataclasses.replace(FMConfig(), **bad))


def test_new_corruptions_off_keep_old_configs():
    """Roots written before range_noise / region_confusion existed keep their config dict."""
    assert set(SyntheticConfig().to_dict()['fm']) == OLD_FM_KEYS
    d = SyntheticConfig(fm=FMConfig(range_noise=0.001, region_confusion=0.2)).to_dict()['fm']
    assert {'range_noise', 'range_noise_corr_px', 'region_confusion', 'region_confusion_pairs'} <= set(d)


def test_off_corruptions_draw_nothing():
    d = np.tile(np.linspace(3.0, 50.0, 60, dtype=np.float32)[:, None], (1, 80))
    sem = np.full(d.shape, ROAD, np.uint8)
    sem[20:30, 10:30] = CAR
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    simulate_fm(d, sem, FMConfig(), r1)
    simulate_fm(d, sem, dataclasses.replace(FMConfig(), range_noise=0.0, region_confusion=0.0), r2)
    assert r1.random() == r2.random()


def test_range_noise_grows_with_range_on_a_ramp():
    h, w = 200, 300
    d = np.tile(np.linspace(2.0, 60.0, h, dtype=np.float32)[:, None], (1, w))
    off = dataclasses.replace(fm_profile('clean'), range_noise=0.002, range_noise_corr_px=6.0)
    errs = []
    for seed in range(8):
        ds, _, _ = corrupt_depth(d, off, np.random.default_rng(seed))
        errs.append(ds / d - 1)
    e = np.concatenate(errs, 1)
    near, far = e[d[:, 0] < 10].std(), e[d[:, 0] > 45].std()
    assert near == pytest.approx(0.002 * 6, rel=0.35)
    assert far == pytest.approx(0.002 * 52.5, rel=0.25)


def test_region_confusion_flips_whole_segments():
    sem = np.full((60, 200), ROAD, np.uint8)
    for k in range(20):  # 20 separate cars
        sem[10:20, 10 * k + 2:10 * k + 8] = CAR
    cfg = dataclasses.replace(fm_profile('clean'), region_confusion=0.3)
    flipped = []
    for seed in range(10):
        out = corrupt_semantics(sem, cfg, np.random.default_rng(seed))
        for k in range(20):
            seg = out[10:20, 10 * k + 2:10 * k + 8]
            assert len(np.unique(seg)) == 1 and seg[0, 0] in (CAR, TRUCK)  # whole segments only
            flipped.append(seg[0, 0] == TRUCK)
        assert (out[sem == ROAD] == ROAD).all()  # road is in no pair: untouched
    assert np.mean(flipped) == pytest.approx(0.3, abs=0.08)


# ---------------------------------------------------------------- measured on rendered maps

@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    """A 4-keyframe, 6-camera sequence of the default layout at 112x200 (perfect caches, GT)."""
    from shelfocc.robustness.suite import synthetic_sequence
    work = str(tmp_path_factory.mktemp('suite'))
    root, cfg = synthetic_sequence(work, 'default', frames=4, map_hw=MAP_HW)
    return work, root, cfg


def _perfect_maps(root):
    from shelfocc.fileio import load_depth, load_semantics
    from shelfocc.fileio.infos import load_infos
    from shelfocc.synthetic.generator import INFO_STEM
    _, infos = load_infos(os.path.join(root, 'infos', f'{INFO_STEM}.pkl'))
    out = []
    for info in infos:
        for ci in info['images'].values():
            stem = os.path.splitext(ci['img_path'])[0]
            d, _ = load_depth(os.path.join(root, 'depth', 'gt', stem + '.npz'))
            s = load_semantics(os.path.join(root, 'semantics', 'gt', stem + '.png'))
            out.append((d, s))
    return out


def _errors(maps, profile, seeds=3):
    """Measured errors of a profile against the clean render, over every view and ``seeds`` draws."""
    import cv2
    fm = fm_profile(profile)
    scales, rel, depth, wild = [], [], [], []
    n = dict(changed=0, known=0, car_truck=0, car=0, side_terr=0, side=0, bleed=0, bg=0)
    k = np.ones((9, 9), np.uint8)
    for seed in range(seeds):
        for v, (d, s) in enumerate(maps):
            ds, _, ss = simulate_fm(d, s, fm, np.random.default_rng([seed, v]))
            ok = (d > 0) & (ds > 0)
            r = np.log(ds[ok] / d[ok])
            med = np.median(r)
            scales.append(med)
            wild.append(np.abs(r - med) > 0.25)
            # the range slope away from depth jumps (where flying pixels live)
            far_nb = cv2.dilate(np.where(d > 0, d, 1e4).astype(np.float32), k)
            near_nb = cv2.erode(np.where(d > 0, d, 1e4).astype(np.float32), k)
            smooth = (far_nb < 1.1 * near_nb)[ok]
            rel.append((r - med)[smooth])
            depth.append(d[ok][smooth])
            known = s != IGNORE
            bg = (s > 10) & known
            for key, a, b in (('changed', known & (ss != s), known),
                              ('car_truck', (s == CAR) & (ss == TRUCK), s == CAR),
                              ('side_terr', (s == SIDEWALK) & (ss == TERRAIN), s == SIDEWALK),
                              ('bleed', bg & (ss <= 10), bg)):
                n[key] += int(a.sum())
                n[{'changed': 'known', 'car_truck': 'car', 'side_terr': 'side', 'bleed': 'bg'}[key]] += int(b.sum())
    rel, depth, wild = np.concatenate(rel), np.concatenate(depth), np.concatenate(wild)

    def robust_sd(x):
        return 1.4826 * np.median(np.abs(x - np.median(x)))
    near, far = (depth > 3) & (depth < 10), (depth > 25) & (depth < 60)
    return dict(scale_sd=float(np.std(scales)), slope=float((robust_sd(rel[far]) - robust_sd(rel[near]))
                                                            / (np.median(depth[far]) - np.median(depth[near]))),
                wild=float(wild.mean()), changed=n['changed'] / n['known'], car_truck=n['car_truck'] / n['car'],
                side_terr=n['side_terr'] / n['side'], bleed=n['bleed'] / n['bg'])


@pytest.fixture(scope='module')
def errors(tiny):
    maps = _perfect_maps(tiny[1])
    return {p: _errors(maps, p) for p in FM_PROFILES}


def test_clean_is_the_render(tiny):
    maps = _perfect_maps(tiny[1])
    for d, s in maps[:6]:
        ds, _, ss = simulate_fm(d, s, fm_profile('clean'), np.random.default_rng(0))
        np.testing.assert_array_equal(ds, d)
        np.testing.assert_array_equal(ss, s)


def test_each_profile_changes_the_error_it_names(errors):
    e, dflt = errors, errors['default']
    # per-image scale bias: sd of the per-image median log ratio
    assert e['scale_bias']['scale_sd'] == pytest.approx(0.045, rel=0.3)
    assert e['scale_bias']['scale_sd'] > 1.25 * dflt['scale_sd']
    assert e['clean']['scale_sd'] == 0 and e['mild']['scale_sd'] < dflt['scale_sd']
    # relative error growing with range: slope of its robust sd (per metre of depth)
    assert e['range_noise']['slope'] > 0.0012 and e['range_noise']['slope'] > 3 * abs(dflt['slope'])
    assert abs(dflt['slope']) < 0.0006
    # flying pixels and outliers: share of pixels off by more than 25 % (after the image's scale)
    assert e['flying_outliers']['wild'] > 2 * dflt['wild']
    assert e['clean']['wild'] == 0 and e['mild']['wild'] < dflt['wild']
    # weak segmenter: more labels changed, region confusion, wider bleeding
    assert e['weak_segmenter']['changed'] > 1.8 * dflt['changed']
    assert e['weak_segmenter']['car_truck'] > 0.1 and dflt['car_truck'] < 0.01
    assert e['weak_segmenter']['side_terr'] > 0.1 and dflt['side_terr'] < 0.02
    assert e['weak_segmenter']['bleed'] > 1.5 * dflt['bleed']
    assert e['clean']['changed'] == 0 and e['mild']['changed'] < dflt['changed']
    # harsh: worse than default on every axis
    for k in ('scale_sd', 'slope', 'wild', 'changed', 'car_truck'):
        assert e['harsh'][k] > dflt[k], k


# ---------------------------------------------------------------- engine floors

@pytest.fixture(scope='module')
def engine_scores(tiny):
    from shelfocc.robustness.suite import Case, engine_config, profile_caches, run_engine, score_labels
    from shelfocc.synthetic.generator import INFO_STEM
    work, root, cfg = tiny
    out = {}
    for prof in ('default', 'flying_outliers'):
        depth, sem = profile_caches(root, cfg.seed, prof)
        case = Case(prof, 'synthetic', 'default', prof, root, os.path.join(root, 'infos', f'{INFO_STEM}.pkl'),
                    depth, sem, os.path.join(root, 'gts'))
        for v in ('full', 'naive'):
            dst = os.path.join(work, 'labels', prof, v)
            run_engine(case, engine_config(v), dst, run_labels)
            out[prof, v] = score_labels(dst, case.gt_root)
    return out


def test_full_and_naive_floors(engine_scores):
    s = engine_scores
    # measured 2026-12 (4 frames, 112x200): default full 24.3 / 25.0, naive 26.0 / 30.5;
    # flying_outliers full 15.9 / 20.8, naive 21.0 / 24.4 (mIoU15 / IoU): floors leave ~5 points
    floors = {('default', 'full'): (0.19, 0.20), ('default', 'naive'): (0.20, 0.25),
              ('flying_outliers', 'full'): (0.11, 0.16), ('flying_outliers', 'naive'): (0.16, 0.19)}
    for key, (miou, iou) in floors.items():
        assert s[key]['miou_15'] >= miou, (key, s[key]['miou_15'])
        assert s[key]['iou'] >= iou, (key, s[key]['iou'])
    for prof in ('default', 'flying_outliers'):
        # dynamic handling: far fewer dynamic voxels in free space than naive fusion
        assert s[prof, 'full']['dyn_in_free'] < 0.5 * s[prof, 'naive']['dyn_in_free']
        # the noisier profile costs both
        assert s['flying_outliers', 'full']['miou_15'] < s['default', 'full']['miou_15']
    # the filter keeps outliers out: full is more precise than naive on heavy outliers
    assert s['flying_outliers', 'full']['occ_precision'] > s['flying_outliers', 'naive']['occ_precision'] + 0.05


# ---------------------------------------------------------------- map size

def _bled_share(hw, cfg):
    """Share of the background of a map with one car (a centred rectangle, a quarter of the width) that the
    segmenter labels car: the bleeding band's area against the object's."""
    h, w = hw
    sem = np.full(hw, ROAD, np.uint8)
    sem[h // 4:3 * h // 4, 3 * w // 8:5 * w // 8] = CAR
    out = corrupt_semantics(sem, cfg, np.random.default_rng(0))
    return ((out == CAR) & (sem != CAR)).sum() / (sem == CAR).sum()


def test_profiles_keep_their_angular_size_at_every_map_size():
    ref = fm_profile('default')
    assert fm_profile('default', (225, 400)) == ref  # the size they are given for: unchanged
    big = fm_profile('weak_segmenter', (450, 800))
    small = fm_profile('weak_segmenter')
    assert (big.bleed_px, big.flying_px, big.sky_label_reach) == (2 * small.bleed_px, 2 * small.flying_px,
                                                                 2 * small.sky_label_reach)
    assert big.noise_corr_px == 2 * small.noise_corr_px and big.small_object_px == 4 * small.small_object_px
    assert (big.rel_noise, big.region_confusion, big.small_object_drop) == (small.rel_noise, small.region_confusion,
                                                                          small.small_object_drop)
    assert fm_profile('clean', (450, 800)).bleed_px == 0  # an error that is off stays off
    with pytest.raises(ValueError, match='map_hw'):
        fm_profile('default', (0, 400))
    # the same object at twice the resolution: the bled band covers the same share of it (bleeding alone)
    only_bleed = dataclasses.replace(fm_profile('clean'), bleed_px=2)
    for hw in ((90, 160), (225, 400)):
        big_hw = (2 * hw[0], 2 * hw[1])
        a, b = _bled_share(hw, at_map_size(only_bleed, hw)), _bled_share(big_hw, at_map_size(only_bleed, big_hw))
        assert b == pytest.approx(a, rel=0.05)
        # the small map's band in pixels, on the big map: half the angular width
        assert _bled_share(big_hw, at_map_size(only_bleed, hw)) == pytest.approx(a / 2, rel=0.1)
