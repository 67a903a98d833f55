"""One labelled line per metric convention, for the mmengine metric dicts of ``OccupancyMetric`` and
``RayIoUMetric`` (what ``Runner.test()`` returns, e.g. ``occ/mIoU_15``); ``tools/test.py`` prints it."""
from __future__ import annotations

import math

from shelfocc.core.metrics import MIOU_CONVENTIONS
from shelfocc.core.rayiou import RAYIOU_THRESHOLDS

_OCC_KEYS = {'miou_17': 'mIoU_17', 'miou_15': 'mIoU_15', 'miou_17_sum_over_15': 'mIoU_17_sum_over_15'}

#: ``(metric name without its prefix, label)`` in print order.
METRIC_LABELS = (
    *((_OCC_KEYS[key], label) for key, label in MIOU_CONVENTIONS),
    ('IoU', 'geometric IoU (occupied vs free, Occ3D protocol)'),
    ('IoU_15', 'geometric IoU, GT others/other_flat voxels removed'),
    *((f'RayIoU_17@{t:g}', f'RayIoU@{t:g}m, 17-class mean (SparseOcc, as published)') for t in RAYIOU_THRESHOLDS),
    ('RayIoU_17', 'mRayIoU, 17-class mean over 1/2/4 m (as published)'),
    *((f'RayIoU_15@{t:g}', f'RayIoU@{t:g}m, 15-class mean (others/other_flat left out of the mean)')
      for t in RAYIOU_THRESHOLDS),
    ('RayIoU_15', 'mRayIoU, 15-class mean over 1/2/4 m'),
)


def format_metric_summary(metrics: dict) -> str:
    """``label  value  [key]`` for every convention of :data:`METRIC_LABELS` found in ``metrics``
    (keys with or without an evaluator prefix such as ``occ/``; values in percent). Empty when none."""
    by_name = {}
    for key, value in metrics.items():
        by_name.setdefault(str(key).rsplit('/', 1)[-1], (key, value))
    rows = [(label, *by_name[name]) for name, label in METRIC_LABELS if name in by_name]
    if not rows:
        return ''
    width = max(len(label) for label, _, _ in rows)

    def num(v):
        v = float(v)
        return '   nan' if math.isnan(v) else f'{v:6.2f}'

    return '\n'.join(['Scores by convention (percent)'] +
                     [f'{label:<{width}}  {num(value)}  [{key}]' for label, key, value in rows])
