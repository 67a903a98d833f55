"""``OccupancyMetric``: the official Occ3D protocol as an mmengine ``BaseMetric``."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from mmdet3d.registry import METRICS
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from shelfocc.core.classes import OCC3D_CLASSES, ClassSet, get_class_set
from shelfocc.core.metrics import format_occ3d_table, occ3d_confusion, occ3d_scores, sum_confusions


def to_numpy(x: torch.Tensor | np.ndarray) -> np.ndarray:
    """A tensor or array as a numpy array (CPU)."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def sample_arrays(ds: dict) -> tuple[str | int, np.ndarray, np.ndarray, np.ndarray]:
    """``(token, pred (X,Y,Z), gt (X,Y,Z), mask_eval (X,Y,Z) bool)`` of one packed data sample."""
    token = ds.get('token', ds.get('sample_idx', '?'))
    if 'pred_occ' not in ds:
        raise KeyError(f'sample {token!r}: no pred_occ in the model output')
    ann = ds.get('eval_ann_info')
    if not ann or 'voxel_semantics' not in ann:
        raise KeyError(f'sample {token!r}: no eval_ann_info.voxel_semantics '
                       '(put LoadShelfOccLabels in the test pipeline)')
    pred = to_numpy(ds['pred_occ']['semantics']).astype(np.int64)
    gt = to_numpy(ann['voxel_semantics']).astype(np.int64)
    mask = to_numpy(ann['mask_eval']).astype(bool)
    return token, pred, gt, mask


@METRICS.register_module()
class OccupancyMetric(BaseMetric):
    """Occ3D mIoU (17 and 15 classes), geometric IoU and the per-class table.

    ``process`` keeps one ``(18, 18) int64`` confusion matrix per sample (over the GT
    ``eval_ann_info.mask_eval`` voxels, by default ``mask_camera``) in ``self.results``;
    ``compute_metrics`` sums them (one matrix over the whole set) and scores with
    :func:`shelfocc.core.metrics.occ3d_scores`, so multi-process evaluation is exact and nothing
    carries over between evaluations.

    Returned keys (percent), one per convention of the literature (:data:`~shelfocc.core.metrics.MIOU_CONVENTIONS`):

    * ``mIoU_17`` (and ``mIoU``, the same number under its older name): mean over 17 classes;
    * ``mIoU_15``: mean over 15 classes with the GT others/other_flat voxels removed
      (GaussianFlowOcc, ShelfOcc);
    * ``mIoU_17_sum_over_15``: ``mIoU_17 * 17 / 15``, the rescaling of the published baseline rows;
    * ``IoU`` (geometric, Occ3D protocol), ``IoU_15`` (geometric, GT others/other_flat removed);
    * ``IoU_<class>`` per class (17-class protocol) and ``num_frames``.

    Another class list (``class_list``, a preset name of :data:`shelfocc.core.classes.CLASS_SETS`, e.g.
    ``'occ3d-waymo'``; by default the dataset's ``metainfo['class_list']``, else Occ3D-nuScenes): the
    matrices are its ``num_classes`` square and the keys ``mIoU`` (its averaged classes), ``IoU``
    (geometric, its free id), ``IoU_<class>`` and ``num_frames``. A ``class_list`` other than the
    dataset's is an error.
    """

    default_prefix = 'occ'

    def __init__(self, collect_device: str = 'cpu', prefix=None, log_table: bool = True,
                 class_list: str | None = None):
        super().__init__(collect_device=collect_device, prefix=prefix)
        self.log_table = log_table
        self.class_list = class_list
        if class_list is not None:
            get_class_set(class_list)  # an unknown name fails at build time

    @property
    def classes(self) -> ClassSet:
        """The class list scored: ``class_list``, else the dataset's, else Occ3D-nuScenes."""
        meta = (self.dataset_meta or {}).get('class_list')
        if self.class_list is not None and meta is not None and meta != self.class_list:
            raise ValueError(f'OccupancyMetric: class_list {self.class_list!r} but the dataset holds {meta!r} labels')
        return get_class_set(self.class_list or meta or 'occ3d-nuscenes')

    def process(self, data_batch: Any, data_samples: Sequence[dict]) -> None:
        n = self.classes.num_classes
        for ds in data_samples:
            token, pred, gt, mask = sample_arrays(ds)
            if pred.shape != gt.shape:
                raise ValueError(f'sample {token!r}: prediction {pred.shape} != GT {gt.shape}')
            self.results.append(dict(token=token, hist=occ3d_confusion(gt, pred, mask, n)))

    def compute_metrics(self, results: list) -> dict:
        cs = self.classes
        hist = sum_confusions(r['hist'] for r in results)
        scores = occ3d_scores(hist, class_set=cs)
        if self.log_table:
            print_log('\n' + format_occ3d_table(scores, num_frames=len(results)), 'current')
        if cs.names != OCC3D_CLASSES:
            out = dict(mIoU=100 * scores['miou'], IoU=100 * scores['geo_iou'])
            out.update({f'IoU_{cs.names[c]}': 100 * scores['iou'][cs.names[c]] for c in cs.semantic_ids})
            out['num_frames'] = len(results)
            return out
        out = dict(mIoU=100 * scores['miou_17'], mIoU_17=100 * scores['miou_17'],
                   mIoU_15=100 * scores['miou_15'],
                   mIoU_17_sum_over_15=100 * scores['miou_17_sum_over_15'],
                   IoU=100 * scores['geo_iou'], IoU_15=100 * scores['geo_iou_15'])
        for name in OCC3D_CLASSES[:17]:
            out[f'IoU_{name}'] = 100 * scores['iou'][name]
        out['num_frames'] = len(results)
        return out
