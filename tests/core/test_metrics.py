"""Occ3D metrics against hand-counted confusion matrices."""
import os

import numpy as np
import pytest

from shelfocc.core.classes import FREE, OCC3D_CLASSES
from shelfocc.core.metrics import (
    drop_gt_classes,
    format_occ3d_table,
    geometric_iou,
    occ3d_confusion,
    occ3d_scores,
    per_class_iou,
    sum_confusions,
)

# Ten voxels, counted by hand below. Index 9 is outside the mask.
GT = np.array([4, 4, 4, 17, 17, 11, 11, 0, 12, 4], dtype=np.uint8)
PRED = np.array([4, 4, 17, 4, 17, 11, 4, 0, 11, 17], dtype=np.uint8)
MASK = np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 0], dtype=np.uint8)

REALDATA = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'shared', 'realdata')


def test_confusion_hand_counted():
    hist = occ3d_confusion(GT, PRED, MASK)
    assert hist.shape == (18, 18) and hist.dtype == np.int64
    expected = np.zeros((18, 18), dtype=np.int64)
    for g, p in [(4, 4), (4, 4), (4, 17), (17, 4), (17, 17), (11, 11), (11, 4), (0, 0), (12, 11)]:
        expected[g, p] += 1
    np.testing.assert_array_equal(hist, expected)
    # the masked-out voxel (gt car, pred free) is not counted
    assert hist[4, 17] == 1


def test_scores_hand_counted():
    s = occ3d_scores(occ3d_confusion(GT, PRED, MASK))
    # car: TP 2, FN 1 (idx 2), FP 2 (idx 3, 6) -> 2/5
    assert s['iou']['car'] == pytest.approx(0.4)
    # free: TP 1, FN 1 (idx 3), FP 1 (idx 2) -> 1/3
    assert s['iou']['free'] == pytest.approx(1 / 3)
    # driveable_surface: TP 1, FN 1 (idx 6), FP 1 (idx 8, GT other_flat) -> 1/3
    assert s['iou']['driveable_surface'] == pytest.approx(1 / 3)
    assert s['iou']['others'] == pytest.approx(1.0)
    assert s['iou']['other_flat'] == pytest.approx(0.0)
    assert np.isnan(s['iou']['bus'])
    # mIoU-17 over the four present non-free classes (free is not averaged)
    assert s['miou_17'] == pytest.approx((0.4 + 1 / 3 + 1.0 + 0.0) / 4)
    # 15 classes: GT others/other_flat voxels (idx 7, 8) leave the mask: driveable FP disappears
    assert s['iou_15']['car'] == pytest.approx(0.4)
    assert s['iou_15']['driveable_surface'] == pytest.approx(0.5)
    assert 'others' not in s['iou_15'] and 'other_flat' not in s['iou_15']
    assert s['miou_15'] == pytest.approx(0.45)
    # geometry: occupied TP = idx 0,1,5,6,7,8; FP idx 3; FN idx 2
    assert s['geo_iou'] == pytest.approx(6 / 8)
    assert s['geo_iou_15'] == pytest.approx(4 / 6)
    assert s['num_voxels'] == 9


def test_15_class_rows_equal_mask_removal():
    rng = np.random.default_rng(0)
    gt = rng.integers(0, 18, size=(6, 5, 4)).astype(np.uint8)
    pred = rng.integers(0, 18, size=(6, 5, 4)).astype(np.uint8)
    mask = rng.random((6, 5, 4)) < 0.7
    reduced = mask & (gt != 0) & (gt != 12)
    np.testing.assert_array_equal(drop_gt_classes(occ3d_confusion(gt, pred, mask)),
                                  occ3d_confusion(gt, pred, reduced))


def test_sum_of_records_is_one_confusion_over_the_set():
    rng = np.random.default_rng(1)
    gts = [rng.integers(0, 18, size=(4, 4, 3)) for _ in range(5)]
    preds = [rng.integers(0, 18, size=(4, 4, 3)) for _ in range(5)]
    masks = [rng.random((4, 4, 3)) < 0.5 for _ in range(5)]
    total = sum_confusions(occ3d_confusion(g, p, m) for g, p, m in zip(gts, preds, masks))
    whole = occ3d_confusion(np.concatenate(gts), np.concatenate(preds), np.concatenate(masks))
    np.testing.assert_array_equal(total, whole)
    np.testing.assert_array_equal(sum_confusions([]), np.zeros((18, 18), dtype=np.int64))


def test_brute_force_iou():
    rng = np.random.default_rng(2)
    gt = rng.integers(0, 18, size=500)
    pred = np.where(rng.random(500) < 0.6, gt, rng.integers(0, 18, size=500))
    iou = per_class_iou(occ3d_confusion(gt, pred))
    for c in range(18):
        inter = np.sum((gt == c) & (pred == c))
        union = np.sum((gt == c) | (pred == c))
        assert iou[c] == pytest.approx(inter / union)
    occ_g, occ_p = gt != FREE, pred != FREE
    assert geometric_iou(occ3d_confusion(gt, pred)) == pytest.approx(
        np.sum(occ_g & occ_p) / np.sum(occ_g | occ_p))


def test_prediction_in_visible_free_voxel_is_false_positive():
    gt = np.array([17, 17, 4])
    pred = np.array([3, 17, 4])
    s = occ3d_scores(occ3d_confusion(gt, pred))
    assert s['iou']['bus'] == 0.0
    assert s['miou_17'] == pytest.approx(0.5)  # car 1.0, bus 0.0


def test_bad_input():
    with pytest.raises(ValueError, match='shape'):
        occ3d_confusion(np.zeros(3, int), np.zeros(4, int))
    with pytest.raises(ValueError, match='outside'):
        occ3d_confusion(np.array([18]), np.array([0]))
    with pytest.raises(ValueError, match='integers'):
        occ3d_confusion(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='mask shape'):
        occ3d_confusion(np.zeros(3, int), np.zeros(3, int), np.ones(2, bool))
    with pytest.raises(ValueError):
        occ3d_scores(np.zeros((17, 17)))


def test_table_mentions_every_class():
    s = occ3d_scores(occ3d_confusion(GT, PRED, MASK))
    table = format_occ3d_table(s, num_frames=1)
    for name in OCC3D_CLASSES:
        assert name in table
    assert '43.33' in table and '45.00' in table and '75.00' in table


def test_real_label_against_itself():
    path = os.path.join(REALDATA, 'CVPR2023-3D-Occupancy-Prediction', 'data',
                        '29796060110c4163b07f06eff4af0753', 'labels.npz')
    if not os.path.isfile(path):
        pytest.skip('real Occ3D label not available')
    with np.load(path) as z:
        sem, mask = z['semantics'], z['mask_camera']
    s = occ3d_scores(occ3d_confusion(sem, sem, mask))
    assert s['num_voxels'] == 43355  # documented mask_camera size of that file
    present = np.unique(sem[mask.astype(bool)])
    for c in range(18):
        v = s['iou'][OCC3D_CLASSES[c]]
        assert (v == 1.0) if c in present else np.isnan(v)
    assert s['geo_iou'] == 1.0


def test_sum_records_hand_made():
    from shelfocc.core.metrics import sum_records
    out = sum_records([[[1, 2]], np.array([[3, 4]], np.int32)], (1, 2))
    assert out.dtype == np.int64 and out.tolist() == [[4, 6]]
    assert sum_records(iter([]), (2, 3)).tolist() == [[0, 0, 0], [0, 0, 0]]
    with pytest.raises(ValueError, match=r'widget has shape \(2,\), expected \(1, 2\)'):
        sum_records([[1, 2]], (1, 2), 'widget')


# -- the three mIoU conventions of the literature, on one hand-made confusion matrix --------------

OTHERS, CAR, ROAD, OTHER_FLAT = 0, 4, 11, 12
FIFTEEN = [c for c in range(17) if c not in (OTHERS, OTHER_FLAT)]


def _conventions_hist(others_predicted_as):
    """Every class but others/other_flat: 10 voxels predicted right. Car: 2 more missed (predicted
    free). GT others: 6 voxels predicted as ``others_predicted_as``; GT other_flat: 4 voxels predicted
    driveable_surface. 100 free voxels predicted free."""
    hist = np.zeros((18, 18), dtype=np.int64)
    for c in FIFTEEN:
        hist[c, c] = 10
    hist[CAR, FREE] = 2
    hist[OTHERS, others_predicted_as] = 6
    hist[OTHER_FLAT, ROAD] = 4
    hist[FREE, FREE] = 100
    return hist


def test_conventions_differ_when_gt_others_is_predicted_as_another_class():
    """The prediction never predicts others/other_flat; their GT voxels are called car and road."""
    s = occ3d_scores(_conventions_hist(others_predicted_as=CAR))
    # 17-class protocol, by hand: car TP 10, FN 2 (free), FP 6 (GT others) -> 10/18;
    # road TP 10, FP 4 (GT other_flat) -> 10/14; others and other_flat never predicted -> 0;
    # the 13 remaining classes 10/10.
    iou17 = {c: 1.0 for c in FIFTEEN}
    iou17.update({CAR: 10 / 18, ROAD: 10 / 14, OTHERS: 0.0, OTHER_FLAT: 0.0})
    for c, v in iou17.items():
        assert s['iou'][OCC3D_CLASSES[c]] == pytest.approx(v)
    assert s['miou_17'] == pytest.approx((13 + 10 / 18 + 10 / 14) / 17)
    # 17/15 rescaling = the 17 IoUs summed over 15 = (others and other_flat being 0) the 15-class
    # mean of the 17-protocol IoUs: the car and road false positives from GT others/other_flat count
    rescaled = (13 + 10 / 18 + 10 / 14) / 15
    assert s['miou_17_sum_over_15'] == pytest.approx(rescaled)
    assert s['miou_17_sum_over_15'] == pytest.approx(np.mean([iou17[c] for c in FIFTEEN]))
    # 15-class protocol: the GT others/other_flat voxels leave the mask, so their false positives
    # go: car 10/12 (FN 2 only), road 10/10
    assert s['iou_15']['car'] == pytest.approx(10 / 12)
    assert s['iou_15']['driveable_surface'] == pytest.approx(1.0)
    assert s['miou_15'] == pytest.approx((14 + 10 / 12) / 15)
    # the three differ, in this order
    assert s['miou_17'] < s['miou_17_sum_over_15'] < s['miou_15']
    # geometry: occupied GT voxels 15 * 10 + 2 + 6 + 4 = 162, all but the 2 car misses predicted occupied
    assert s['geo_iou'] == pytest.approx(160 / 162)
    assert s['geo_iou_15'] == pytest.approx(150 / 152)


def test_rescaling_counts_others_when_predicted():
    """Predicting the GT others voxels right raises the rescaled number above the 15-class mean of the
    17-protocol IoUs by IoU_others / 15; the 15-class protocol does not see them at all."""
    s = occ3d_scores(_conventions_hist(others_predicted_as=OTHERS))
    # car now TP 10, FN 2 -> 10/12; others TP 6 -> 1; road 10/14; other_flat 0
    assert s['iou']['others'] == pytest.approx(1.0)
    fifteen_mean = (13 + 10 / 12 + 10 / 14) / 15
    assert s['miou_17'] == pytest.approx((13 + 10 / 12 + 10 / 14 + 1.0) / 17)
    assert s['miou_17_sum_over_15'] == pytest.approx(fifteen_mean + 1.0 / 15)
    assert s['miou_15'] == pytest.approx((14 + 10 / 12) / 15)
    # a perfect prediction of all 17 classes: 1 under both protocols, 17/15 under the rescaling
    perfect = np.diag(np.r_[np.full(17, 10), 100]).astype(np.int64)
    p = occ3d_scores(perfect)
    assert p['miou_17'] == pytest.approx(1.0) and p['miou_15'] == pytest.approx(1.0)
    assert p['miou_17_sum_over_15'] == pytest.approx(17 / 15)


def test_rescaling_with_absent_classes_is_the_published_conversion():
    """Classes absent from GT and prediction (NaN) leave the 17-class mean; the rescaling stays x 17/15."""
    s = occ3d_scores(occ3d_confusion(GT, PRED, MASK))         # the ten-voxel case above
    assert s['miou_17_sum_over_15'] == pytest.approx((0.4 + 1 / 3 + 1.0 + 0.0) / 4 * 17 / 15)
    # SelfOcc's and GaussTR's published 17-class numbers become the 15-class tables' rows
    from shelfocc.core.metrics import miou17_sum_over_15
    assert round(100 * miou17_sum_over_15(0.0930), 2) == 10.54
    assert round(100 * miou17_sum_over_15(0.1170), 2) == 13.26
    assert np.isnan(miou17_sum_over_15(float('nan')))


def test_table_names_every_convention():
    from shelfocc.core.metrics import MIOU_CONVENTIONS
    s = occ3d_scores(_conventions_hist(others_predicted_as=CAR))
    table = format_occ3d_table(s)
    for key, label in MIOU_CONVENTIONS:
        line = [x for x in table.splitlines() if x.startswith(label)]
        assert len(line) == 1 and line[0].endswith(f'[{key}]'), key
        assert f'{100 * s[key]:.2f}' in line[0]
    assert 'geometric IoU' in table and '[geo_iou]' in table
    # an older result without the new key still prints it, from its miou_17
    old = {k: v for k, v in s.items() if k != 'miou_17_sum_over_15'}
    assert f'{100 * s["miou_17_sum_over_15"]:.2f}' in format_occ3d_table(old)
