"""``RayIoUMetric``: SparseOcc's RayIoU on the CPU as an mmengine ``BaseMetric``."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from mmdet3d.registry import METRICS
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from shelfocc.core.grid import OCC3D_RANGE, OCC3D_VOXEL_SIZE, VoxelGrid
from shelfocc.core.rayiou import (
    RAYIOU_THRESHOLDS,
    format_rayiou_table,
    ray_directions,
    rayiou_counts,
    rayiou_scores,
    select_ray_origins,
    sum_ray_counts,
)
from shelfocc.mm.evaluation.metrics.occupancy_metric import sample_arrays


@METRICS.register_module()
class RayIoUMetric(BaseMetric):
    """RayIoU at 1, 2 and 4 m with its 17- and 15-class means (:mod:`shelfocc.core.rayiou`).

    Per sample the origins are the LiDAR positions of every keyframe of the sample's scene in its
    ego frame (``scene_ego2global``, ``scene_lidar2ego`` and ``frame_idx`` metainfo, which
    ``ShelfOccDataset(load_scene_poses=True)`` provides), at most 8; 14,040 rays per origin are cast
    through prediction and GT and the per-class counts (a ``(5, 18) int64`` record) go to
    ``self.results``; ``compute_metrics`` sums and scores them.

    Returned keys (percent): ``RayIoU_17`` (the mean over the thresholds of the 17-class means, as
    SparseOcc publishes it; also under its older name ``RayIoU``), ``RayIoU_17@1``/``@2``/``@4``
    (also ``RayIoU@1``/...), the 15-class means ``RayIoU_15`` and ``RayIoU_15@1``/... (the same
    per-class IoUs, others and other_flat left out of the mean; their rays are not removed), and
    ``num_rays``.

    Args:
        pc_range, voxel_size: the label grid (default Occ3D).
        thresholds: depth tolerances in metres.
    """

    default_prefix = 'ray'

    def __init__(self, pc_range=OCC3D_RANGE, voxel_size=OCC3D_VOXEL_SIZE,
                 thresholds=RAYIOU_THRESHOLDS, collect_device: str = 'cpu', prefix=None,
                 log_table: bool = True):
        super().__init__(collect_device=collect_device, prefix=prefix)
        self.grid = VoxelGrid(tuple(pc_range), voxel_size)
        self.thresholds = tuple(float(t) for t in thresholds)
        self.directions = ray_directions()
        self.log_table = log_table

    def origins(self, ds: dict) -> np.ndarray:
        """``(K, 3) float64`` RayIoU origins of one sample (its scene's LiDAR positions)."""
        missing = [k for k in ('scene_ego2global', 'scene_lidar2ego', 'frame_idx') if k not in ds]
        if missing:
            raise KeyError(f'sample {ds.get("token", "?")!r}: RayIoU needs metainfo {missing}; '
                           'set load_scene_poses=True in the dataset and keep them in '
                           'PackShelfOccInputs.meta_keys')
        return select_ray_origins(np.asarray(ds['scene_ego2global']),
                                  np.asarray(ds['scene_lidar2ego']), int(ds['frame_idx']))

    def process(self, data_batch: Any, data_samples: Sequence[dict]) -> None:
        for ds in data_samples:
            token, pred, gt, _ = sample_arrays(ds)
            counts = rayiou_counts(pred, gt, self.origins(ds), grid=self.grid,
                                   thresholds=self.thresholds, directions=self.directions)
            self.results.append(dict(token=token, counts=counts))

    def compute_metrics(self, results: list) -> dict:
        counts = sum_ray_counts((r['counts'] for r in results), len(self.thresholds))
        scores = rayiou_scores(counts, self.thresholds)
        if self.log_table:
            print_log('\n' + format_rayiou_table(scores), 'current')
        out = dict(RayIoU=100 * scores['mrayiou'], RayIoU_17=100 * scores['mrayiou'],
                   RayIoU_15=100 * scores['mrayiou_15'])
        for t in self.thresholds:
            out[f'RayIoU@{t:g}'] = 100 * scores['rayiou'][t]
            out[f'RayIoU_17@{t:g}'] = 100 * scores['rayiou'][t]
            out[f'RayIoU_15@{t:g}'] = 100 * scores['rayiou_15'][t]
        out['num_rays'] = scores['num_rays']
        return out
