"""Occ3D occupancy metrics: confusion matrices, per-class IoU, mIoU (17 and 15 classes), geometric IoU.

The official Occ3D-nuScenes protocol (CVPR 2023 occupancy challenge ``Metric_mIoU``):

* keep the voxels where the **GT** ``mask_camera`` is set;
* accumulate **one** 18 x 18 confusion matrix over the whole evaluation set (rows = GT, columns =
  prediction, ``bincount(18 * gt + pred)``); never average per sample;
* ``IoU_c = TP / (TP + FP + FN)``; ``mIoU`` (17 classes) = nanmean over classes 0..16. Free (17) is a
  full row and column (an object predicted in a visible free voxel is a false positive of that
  class) but its own IoU is not averaged. A class absent from both GT and prediction has IoU NaN and
  is left out of the mean.
* 15-class variant (GaussianFlowOcc, ShelfOcc tables): GT voxels of class 0 (others) or 12
  (other_flat) are removed from the mask entirely, and the mean runs over 1..11 and 13..16.
  Removing voxels by their GT class removes whole **rows** of the confusion matrix, so the
  per-sample 18 x 18 record below is enough for both variants (:func:`drop_gt_classes`).
* geometric IoU: occupied (label != 17) versus free inside the same mask.
* the 17-class mean rescaled to 15 classes (``miou_17_sum_over_15 = miou_17 * 17 / 15``): how the
  baseline rows of the ShelfOcc / GaussianFlowOcc tables were made from their authors' 17-class
  numbers (SelfOcc, OccNeRF, GaussianOcc, GaussTR, EasyOcc). With all 17 IoUs defined it is their
  sum divided by 15, i.e. the 15-class mean of the 17-protocol IoUs **plus** the IoUs of others and
  other_flat over 15 (0 for a method that never predicts them). It is not a 15-class mIoU: GT
  others/other_flat voxels stay in the mask, so where the method predicts another class for them
  those voxels are false positives of that class, which the 15-class protocol (``miou_15``) does not
  count. With classes absent from GT and prediction (NaN IoU) it stays ``miou_17 * 17 / 15``, the
  published conversion. Always name the convention of a number.

Other class lists (:class:`~shelfocc.core.classes.ClassSet`, e.g. Occ3D-Waymo): pass ``class_set``; the
matrix is ``num_classes`` square, free is that list's free id, ``miou`` averages its ``averaged_ids``
(every non-free class unless the list names some) and geometric IoU counts every non-free label as
occupied. The 15-class variant and the 17/15 rescaling are Occ3D-nuScenes conventions and exist only
for that list.

Use for exact distributed evaluation (e.g. an mmengine ``BaseMetric``): per sample call
:func:`occ3d_confusion` and keep the ``(18, 18) int64`` record; in the reduce step sum the records
(:func:`sum_confusions`) and call :func:`occ3d_scores`. Pure numpy, no I/O.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import FREE, NUM_CLASSES, OCC3D_CLASSES, ClassSet

#: Classes averaged by the 17-class mIoU (all but free).
MIOU17_CLASSES = tuple(range(17))
#: Classes averaged by the 15-class mIoU: all but others (0), other_flat (12) and free.
MIOU15_CLASSES = tuple(c for c in range(17) if c not in (0, 12))
#: GT classes whose voxels the 15-class protocol removes from the evaluation mask.
MIOU15_DROPPED_GT = (0, 12)

#: The mIoU conventions of the literature, keyed as :func:`occ3d_scores` returns them, with the label
#: every table prints for them.
MIOU_CONVENTIONS = (
    ('miou_17', 'mIoU, 17 classes (Occ3D protocol)'),
    ('miou_15', 'mIoU, 15 classes, GT others/other_flat voxels removed (GaussianFlowOcc, ShelfOcc)'),
    ('miou_17_sum_over_15', 'mIoU-17 x 17/15 (published baselines; the 17 IoUs summed / 15)'),
)


def label_pair(gt: ArrayLike, pred: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``(gt, pred)`` as arrays after checking they have one shape and integer labels."""
    gt = np.asarray(gt)
    pred = np.asarray(pred)
    if gt.shape != pred.shape:
        raise ValueError(f'gt shape {gt.shape} != pred shape {pred.shape}')
    for name, arr in (('gt', gt), ('pred', pred)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f'{name} labels must be integers, got dtype {arr.dtype}')
    return gt, pred


def occ3d_confusion(gt: np.ndarray, pred: np.ndarray, mask: ArrayLike | None = None,
                    num_classes: int = NUM_CLASSES) -> np.ndarray:
    """Confusion matrix of one sample over the masked voxels.

    Args:
        gt: ``(*)`` integer GT labels in ``0 .. num_classes - 1`` (Occ3D: ``(200, 200, 16) uint8``,
            17 = free).
        pred: ``(*)`` integer predicted labels, same shape and range.
        mask: optional ``(*)`` bool-like (uint8 0/1 accepted) evaluation mask, usually the GT
            ``mask_camera``; None evaluates every voxel.
        num_classes: number of labels including free (18 for Occ3D).

    Returns:
        ``(num_classes, num_classes) int64``; entry ``[g, p]`` counts masked voxels with GT ``g`` and
        prediction ``p``.

    Raises:
        ValueError: on a shape mismatch or labels outside ``0 .. num_classes - 1``.
    """
    gt, pred = label_pair(gt, pred)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != gt.shape:
            raise ValueError(f'mask shape {mask.shape} != gt shape {gt.shape}')
        sel = mask.astype(bool)
        gt = gt[sel]
        pred = pred[sel]
    gt = gt.reshape(-1).astype(np.int64)
    pred = pred.reshape(-1).astype(np.int64)
    for name, arr in (('gt', gt), ('pred', pred)):
        if arr.size and (arr.min() < 0 or arr.max() >= num_classes):
            raise ValueError(f'{name} labels outside 0..{num_classes - 1} '
                             f'(min {arr.min()}, max {arr.max()})')
    hist = np.bincount(num_classes * gt + pred, minlength=num_classes ** 2)
    return hist.reshape(num_classes, num_classes).astype(np.int64)


def sum_records(records: Iterable[ArrayLike], shape: tuple, what: str = 'record') -> np.ndarray:
    """``int64`` sum of per-sample count arrays of one ``shape`` (zeros of ``shape`` for no records).

    Raises ``ValueError`` ``<what> has shape ..., expected ...`` on a record of another shape.
    """
    out = np.zeros(shape, dtype=np.int64)
    for r in records:
        r = np.asarray(r)
        if r.shape != out.shape:
            raise ValueError(f'{what} has shape {r.shape}, expected {out.shape}')
        out += r.astype(np.int64)
    return out


def sum_confusions(records: Iterable[ArrayLike]) -> np.ndarray:
    """Sum per-sample confusion matrices: ``(C, C) int64`` (zeros of 18 x 18 for no records)."""
    records = list(records)
    shape = np.shape(records[0]) if records else (NUM_CLASSES, NUM_CLASSES)
    return sum_records(records, shape, 'confusion record')


def drop_gt_classes(hist: np.ndarray, classes: Iterable[int] = MIOU15_DROPPED_GT) -> np.ndarray:
    """The confusion matrix with the voxels of GT ``classes`` removed (their rows zeroed).

    Equal to recomputing the matrix with those GT voxels removed from the mask.
    """
    out = np.array(hist, dtype=np.int64, copy=True)
    out[list(classes), :] = 0
    return out


def per_class_iou(hist: np.ndarray) -> np.ndarray:
    """``(C,) float64`` IoU of every label, ``TP / (TP + FP + FN)``; NaN where the class is absent
    from both GT and prediction (``TP + FP + FN == 0``)."""
    hist = np.asarray(hist, dtype=np.float64)
    tp = np.diag(hist)
    denom = hist.sum(axis=1) + hist.sum(axis=0) - tp
    iou = np.full(tp.shape, np.nan)
    ok = denom > 0
    iou[ok] = tp[ok] / denom[ok]
    return iou


def geometric_iou(hist: np.ndarray, free: int = FREE) -> float:
    """Occupied-versus-free IoU from a confusion matrix (occupied = any label but ``free``).

    NaN when nothing is occupied in GT or prediction.
    """
    hist = np.asarray(hist, dtype=np.float64)
    occ = np.ones(hist.shape[0], dtype=bool)
    occ[free] = False
    tp = hist[np.ix_(occ, occ)].sum()
    fp = hist[free, occ].sum()
    fn = hist[occ, free].sum()
    denom = tp + fp + fn
    return float(tp / denom) if denom > 0 else float('nan')


def _nanmean(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=np.float64)
    ok = ~np.isnan(values)
    return float(values[ok].mean()) if ok.any() else float('nan')


def miou17_sum_over_15(miou_17: float) -> float:
    """The 17-class mIoU rescaled to 15 classes, ``miou_17 * 17 / 15`` (NaN stays NaN).

    The conversion the baseline rows of the 15-class tables apply to their authors' 17-class numbers
    (SelfOcc 9.30 -> 10.54, GaussTR 11.70 -> 13.26); not the 15-class protocol (``miou_15``).
    """
    return float(miou_17) * len(MIOU17_CLASSES) / len(MIOU15_CLASSES)


def occ3d_scores(hist: np.ndarray, class_names: Sequence[str] = OCC3D_CLASSES,
                 class_set: ClassSet | None = None) -> dict:
    """All Occ3D scores from an accumulated ``(18, 18)`` confusion matrix (``(C, C)`` for ``class_set``).

    Returns a dict (fractions in [0, 1], NaN where undefined):

    * ``iou``: ``{class_name: IoU}`` for the 18 labels (17-class protocol, free included);
    * ``miou``: the class list's main mean (Occ3D-nuScenes: ``miou_17``);
    * ``miou_17``: nanmean of classes 0..16;
    * ``iou_15``: ``{class_name: IoU}`` of the 15 classes under the 15-class protocol (GT
      others/other_flat voxels removed);
    * ``miou_15``: nanmean of ``iou_15``;
    * ``miou_17_sum_over_15``: ``miou_17 * 17 / 15``, the published baselines' rescaling of their
      17-class numbers (the sum of the 17 IoUs over 15 when all are defined; see the module docstring);
    * ``geo_iou``: occupied vs free over the full mask; ``geo_iou_15``: the same with GT
      others/other_flat voxels removed;
    * ``num_voxels``: number of evaluated voxels (full mask).

    With a ``class_set`` other than Occ3D-nuScenes: ``classes`` (its name), ``iou`` over its labels,
    ``miou`` over its ``averaged_ids``, ``geo_iou`` (occupied = not its free id) and ``num_voxels``.
    """
    hist = np.asarray(hist, dtype=np.int64)
    if class_set is not None and class_set.names != OCC3D_CLASSES:
        return class_set_scores(hist, class_set)
    if hist.shape != (NUM_CLASSES, NUM_CLASSES):
        raise ValueError(f'expected an ({NUM_CLASSES}, {NUM_CLASSES}) confusion matrix, got {hist.shape}')
    iou17 = per_class_iou(hist)
    hist15 = drop_gt_classes(hist)
    iou15 = per_class_iou(hist15)
    miou17 = _nanmean(iou17[list(MIOU17_CLASSES)])
    return {
        'iou': {class_names[c]: float(iou17[c]) for c in range(NUM_CLASSES)},
        'miou': miou17,
        'miou_17': miou17,
        'miou_17_sum_over_15': miou17_sum_over_15(miou17),
        'iou_15': {class_names[c]: float(iou15[c]) for c in MIOU15_CLASSES},
        'miou_15': _nanmean(iou15[list(MIOU15_CLASSES)]),
        'geo_iou': geometric_iou(hist),
        'geo_iou_15': geometric_iou(hist15),
        'num_voxels': int(hist.sum()),
    }


def class_set_scores(hist: np.ndarray, class_set: ClassSet) -> dict:
    """The scores of a ``(C, C)`` confusion matrix of ``class_set`` (see :func:`occ3d_scores`)."""
    c = class_set.num_classes
    if hist.shape != (c, c):
        raise ValueError(f'expected a ({c}, {c}) confusion matrix for the {class_set.name} class list, '
                         f'got {hist.shape}')
    iou = per_class_iou(hist)
    return {'classes': class_set.name, 'iou': {class_set.names[i]: float(iou[i]) for i in range(c)},
            'miou': _nanmean(iou[list(class_set.averaged_ids)]), 'geo_iou': geometric_iou(hist, class_set.free),
            'num_voxels': int(hist.sum())}


def _pct(v: float) -> str:
    return '   nan' if v != v else f'{100.0 * v:6.2f}'


def format_occ3d_table(scores: dict, num_frames: int | None = None, title: str = 'Occ3D (mask_camera)') -> str:
    """A plain-text table of :func:`occ3d_scores` output (percentages)."""
    if 'iou_15' not in scores:  # another class list: one IoU column, its mean
        lines = [f'{title}, {scores.get("classes", "")} classes', f'{"class":<22}{"IoU":>8}', '-' * 30]
        lines += [f'{name:<22}{_pct(v):>8}' for name, v in scores['iou'].items()]
        lines += ['-' * 30, f'{"mIoU":<22}{_pct(scores["miou"]):>8}',
                  f'{"geometric IoU":<22}{_pct(scores["geo_iou"]):>8}']
        if num_frames is not None:
            lines.append(f'{"frames":<22}{num_frames:>8d}')
        return '\n'.join(lines + [f'{"voxels":<22}{scores["num_voxels"]:>8d}'])
    lines = [f'{title}', f'{"class":<22}{"IoU-17":>8}{"IoU-15":>8}', '-' * 38]
    for name, v in scores['iou'].items():
        v15 = scores['iou_15'].get(name)
        lines.append(f'{name:<22}{_pct(v):>8}{(_pct(v15) if v15 is not None else "     -"):>8}')
    lines.append('-' * 38)
    lines.append(f'{"mIoU":<22}{_pct(scores["miou_17"]):>8}{_pct(scores["miou_15"]):>8}')
    lines.append(f'{"geometric IoU":<22}{_pct(scores["geo_iou"]):>8}{_pct(scores["geo_iou_15"]):>8}')
    if num_frames is not None:
        lines.append(f'{"frames":<22}{num_frames:>8d}')
    lines.append(f'{"voxels":<22}{scores["num_voxels"]:>8d}')
    lines.append('IoU-17: Occ3D protocol (all mask_camera voxels); IoU-15: GT others/other_flat voxels removed')
    lines.append(format_conventions(scores))
    return '\n'.join(lines)


def format_conventions(scores: dict) -> str:
    """The mIoU of every convention (:data:`MIOU_CONVENTIONS`) and geometric IoU, one labelled line each,
    with its key in :func:`occ3d_scores` output (percentages). Scores without
    ``miou_17_sum_over_15`` (older result files) get it from their ``miou_17``."""
    values = dict(scores)
    values.setdefault('miou_17_sum_over_15', miou17_sum_over_15(scores['miou_17']))
    rows = [*MIOU_CONVENTIONS, ('geo_iou', 'geometric IoU (occupied vs free, Occ3D protocol)')]
    width = max(len(label) for _, label in rows)
    return '\n'.join(f'{label:<{width}}  {_pct(values[key])}  [{key}]' for key, label in rows)
