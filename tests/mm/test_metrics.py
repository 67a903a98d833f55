"""OccupancyMetric and RayIoUMetric on hand-counted cases, incl. exact split evaluation."""
import math

import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')
import torch  # noqa: E402

SHAPE = (200, 200, 16)


def _sample(pred, gt, mask, token='t', **meta):
    d = dict(token=token, pred_occ=dict(semantics=torch.as_tensor(pred.astype(np.uint8))),
             eval_ann_info=dict(voxel_semantics=gt.astype(np.uint8), mask_eval=mask.astype(bool)))
    d.update(meta)
    return d


def _hand_case():
    """Two frames; counts by hand below."""
    gt1 = np.full(SHAPE, 17, np.uint8)
    pr1 = gt1.copy()
    m1 = np.zeros(SHAPE, bool)
    m1[:10, :10, :] = True                       # 1600 visible voxels
    gt1[0:2, 0:2, 0] = 4                         # 4 car voxels in GT
    pr1[0:2, 0:1, 0] = 4                         # 2 predicted right, 2 predicted free
    pr1[5, 5, 5] = 4                             # 1 car FP in free
    pr1[150, 150, 3] = 4                         # outside the mask: ignored
    gt2 = np.full(SHAPE, 17, np.uint8)
    pr2 = gt2.copy()
    m2 = np.zeros(SHAPE, bool)
    m2[:4, :4, :1] = True                        # 16 visible
    gt2[0, 0, 0] = 0                             # others
    pr2[0, 0, 0] = 4                             # predicted car: FP car, FN others
    gt2[1, 1, 0] = 11
    pr2[1, 1, 0] = 11                            # TP driveable
    return [(pr1, gt1, m1), (pr2, gt2, m2)]


def test_occupancy_hand_counts(plugin):
    from shelfocc.mm.evaluation import OccupancyMetric
    metric = OccupancyMetric(log_table=False)
    metric.process({}, [_sample(p, g, m, f't{i}') for i, (p, g, m) in enumerate(_hand_case())])
    out = metric.compute_metrics(metric.results)
    # car: TP 2, FP 1 (free) + 1 (others in frame 2), FN 2  -> 2 / 6
    assert out['IoU_car'] == pytest.approx(100 * 2 / 6)
    # others: TP 0, FN 1 -> 0; driveable: 1 / 1
    assert out['IoU_others'] == 0.0 and out['IoU_driveable_surface'] == pytest.approx(100.0)
    assert math.isnan(out['IoU_bus'])
    assert out['mIoU'] == pytest.approx(100 * (2 / 6 + 0 + 1) / 3)
    # 15 classes: the GT-others voxel is dropped entirely -> car FP 1 only: 2 / 5
    assert out['mIoU_15'] == pytest.approx(100 * (2 / 5 + 1) / 2)
    # geometric: occupied GT {4 cars, others, driveable} = 6; pred occupied in mask: 2+1 car, car, 11
    # TP: 2 car + others->car + 11 = 4; FP: 1 (5,5,5); FN: 2 -> 4 / 7
    assert out['IoU'] == pytest.approx(100 * 4 / 7)
    assert out['num_frames'] == 2


def _frame_from_counts(counts):
    """One frame whose masked voxels hold ``{(gt, pred): n}``; the rest is free, outside the mask."""
    gt = np.full(SHAPE, 17, np.uint8).reshape(-1)
    pred = gt.copy()
    mask = np.zeros(gt.shape, bool)
    i = 0
    for (g, p), n in counts.items():
        gt[i:i + n], pred[i:i + n], mask[i:i + n] = g, p, True
        i += n
    return pred.reshape(SHAPE), gt.reshape(SHAPE), mask.reshape(SHAPE)


def test_occupancy_every_convention_named(plugin):
    """17-class, 15-class (GT others/other_flat removed) and 17/15-rescaled mIoU, by hand.

    Every class but others/other_flat has 10 right voxels; car 2 more missed; the 6 GT others voxels
    are predicted car and the 4 GT other_flat voxels driveable_surface (neither is ever predicted).
    """
    from shelfocc.mm.evaluation import OccupancyMetric
    fifteen = [c for c in range(17) if c not in (0, 12)]
    counts = {(c, c): 10 for c in fifteen}
    counts.update({(4, 17): 2, (0, 4): 6, (12, 11): 4, (17, 17): 100})
    metric = OccupancyMetric(log_table=False)
    metric.process({}, [_sample(*_frame_from_counts(counts))])
    out = metric.compute_metrics(metric.results)
    # 17-class IoUs: car 10/18, driveable 10/14, others 0, other_flat 0, 13 classes at 1
    assert out['IoU_car'] == pytest.approx(100 * 10 / 18)
    assert out['mIoU_17'] == out['mIoU'] == pytest.approx(100 * (13 + 10 / 18 + 10 / 14) / 17)
    assert out['mIoU_17_sum_over_15'] == pytest.approx(100 * (13 + 10 / 18 + 10 / 14) / 15)
    # 15 classes: the GT others/other_flat voxels leave the mask: car 10/12, driveable 1
    assert out['mIoU_15'] == pytest.approx(100 * (14 + 10 / 12) / 15)
    assert out['IoU'] == pytest.approx(100 * 160 / 162) and out['IoU_15'] == pytest.approx(100 * 150 / 152)


def test_summary_prints_every_convention_by_name(plugin):
    """What tools/test.py prints: one labelled line per convention, with its prefixed key and value."""
    from shelfocc.core.metrics import MIOU_CONVENTIONS
    from shelfocc.mm.evaluation import OccupancyMetric, format_metric_summary
    metric = OccupancyMetric(log_table=False)
    metric.process({}, [_sample(p, g, m, f't{i}') for i, (p, g, m) in enumerate(_hand_case())])
    out = metric.evaluate(2)
    lines = format_metric_summary(out).splitlines()
    names = {'miou_17': 'mIoU_17', 'miou_15': 'mIoU_15', 'miou_17_sum_over_15': 'mIoU_17_sum_over_15'}
    for key, label in MIOU_CONVENTIONS:
        line = [x for x in lines if x.startswith(label)]
        assert len(line) == 1 and line[0].endswith(f'[occ/{names[key]}]')
        assert f'{out["occ/" + names[key]]:.2f}' in line[0]
    # hand case: 17 classes (car 2/6, others 0, driveable 1) -> rescaled x 17/15; 15 classes 2/5 and 1
    assert out['occ/mIoU_17_sum_over_15'] == pytest.approx(100 * (2 / 6 + 0 + 1) / 3 * 17 / 15)
    assert [x for x in lines if x.startswith('geometric IoU (')][0].endswith('[occ/IoU]')
    assert format_metric_summary({'loss': 1.0}) == ''


def test_split_evaluation_is_exact(plugin):
    """Two 'ranks' each processing half the set give the same result as one process."""
    from shelfocc.mm.evaluation import OccupancyMetric
    rng = np.random.default_rng(0)
    samples = []
    for i in range(4):
        g = rng.integers(0, 18, SHAPE).astype(np.uint8)
        p = np.where(rng.random(SHAPE) < 0.5, g, rng.integers(0, 18, SHAPE)).astype(np.uint8)
        samples.append(_sample(p, g, rng.random(SHAPE) < 0.3, f't{i}'))
    one = OccupancyMetric(log_table=False)
    one.process({}, samples)
    a, b = OccupancyMetric(log_table=False), OccupancyMetric(log_table=False)
    a.process({}, samples[:1])
    b.process({}, samples[1:])
    ref = one.compute_metrics(one.results)
    got = a.compute_metrics(a.results + b.results)     # what collect_results hands rank 0
    assert got == pytest.approx(ref)
    # a second evaluation starts from nothing (no state outside self.results)
    assert one.evaluate(4)['occ/mIoU'] == pytest.approx(ref['mIoU'])
    assert one.results == []


def test_rayiou_shifted_wall(plugin):
    """A wall predicted 1.6 m too far scores 0 at 1 m and 100 at 2 and 4 m."""
    from shelfocc.mm.evaluation import RayIoUMetric
    gt = np.full(SHAPE, 17, np.uint8)
    gt[150, 95:105, 2:12] = 15                   # wall at x in [20, 20.4) m, |y| < 2, z < 3.8 m
    pred = np.full(SHAPE, 17, np.uint8)
    pred[154, 90:110, :] = 15                    # shifted 4 voxels = 1.6 m; larger, so that every
    #                                              ray through the GT wall meets it
    e2g = np.eye(4)[None]
    l2e = np.eye(4)
    l2e[2, 3] = 1.73                             # off voxel boundaries (no grazing rays)
    meta = dict(scene_ego2global=e2g, scene_lidar2ego=l2e[None], frame_idx=0)
    metric = RayIoUMetric(log_table=False)
    metric.process({}, [_sample(pred, gt, np.ones(SHAPE, bool), **meta)])
    out = metric.compute_metrics(metric.results)
    assert out['RayIoU@1'] == 0.0
    assert out['RayIoU@2'] == pytest.approx(100.0) and out['RayIoU@4'] == pytest.approx(100.0)
    assert out['RayIoU'] == pytest.approx(200 / 3)
    # every number named by its class set: 17 (as published) and 15; only manmade is present here
    for t, v in (('1', 0.0), ('2', 100.0), ('4', 100.0)):
        assert out[f'RayIoU_17@{t}'] == pytest.approx(v) and out[f'RayIoU_15@{t}'] == pytest.approx(v)
    assert out['RayIoU_17'] == pytest.approx(200 / 3) and out['RayIoU_15'] == pytest.approx(200 / 3)
    assert out['num_rays'] > 0
    # class mismatch: same geometry, wrong class -> 0 everywhere
    metric = RayIoUMetric(log_table=False)
    metric.process({}, [_sample(np.where(gt == 15, 16, 17), gt, np.ones(SHAPE, bool), **meta)])
    out = metric.compute_metrics(metric.results)
    assert out['RayIoU@4'] == 0.0


def test_rayiou_needs_scene_poses(plugin):
    from shelfocc.mm.evaluation import RayIoUMetric
    gt = np.full(SHAPE, 17, np.uint8)
    with pytest.raises(KeyError, match='load_scene_poses'):
        RayIoUMetric().process({}, [_sample(gt, gt, gt == 17)])


def test_occupancy_metric_follows_the_class_list(plugin):
    """Occ3D-Waymo ids (15 = free, 16 labels), by hand: the class list from the dataset's metainfo."""
    from shelfocc.mm.evaluation import OccupancyMetric
    gt = np.full(SHAPE, 15, np.uint8)
    pred = gt.copy()
    mask = np.zeros(SHAPE, bool)
    mask[:4, :4, :2] = True                      # 32 visible
    gt[0, 0:3, 0] = 1                            # 3 vehicle voxels
    pred[0, 0:2, 0] = 1                          # 2 right, 1 predicted free
    pred[3, 3, 1] = 1                            # 1 vehicle FP in free
    gt[1, 1, 0] = pred[1, 1, 0] = 13             # road TP
    gt[2, 2, 0], pred[2, 2, 0] = 14, 13          # walkable predicted road
    metric = OccupancyMetric(log_table=False)
    metric.dataset_meta = dict(class_list='occ3d-waymo')
    metric.process({}, [_sample(pred, gt, mask)])
    assert metric.results[0]['hist'].shape == (16, 16)
    out = metric.compute_metrics(metric.results)
    assert out['IoU_vehicle'] == pytest.approx(100 * 2 / 4)
    assert out['IoU_road'] == pytest.approx(100 * 1 / 2) and out['IoU_walkable'] == 0.0
    assert out['mIoU'] == pytest.approx(100 * (2 / 4 + 1 / 2 + 0) / 3)
    # geometric: GT occupied 5, pred occupied 5 in the mask; TP 4 (2 vehicle, road, walkable->road)
    assert out['IoU'] == pytest.approx(100 * 4 / 6)
    assert 'mIoU_15' not in out and 'IoU_free' not in out and out['num_frames'] == 1
    mismatch = OccupancyMetric(class_list='occ3d-nuscenes', log_table=False)
    mismatch.dataset_meta = dict(class_list='occ3d-waymo')
    with pytest.raises(ValueError, match="class_list 'occ3d-nuscenes' but the dataset holds 'occ3d-waymo'"):
        mismatch.process({}, [_sample(pred, gt, mask)])
    with pytest.raises(KeyError, match='presets'):
        OccupancyMetric(class_list='kitti')
