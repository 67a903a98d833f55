"""Evaluation: mmengine metrics wrapping the pure functions of :mod:`shelfocc.core.metrics` and
:mod:`shelfocc.core.rayiou`."""
from shelfocc.mm.evaluation.metrics import OccupancyMetric, RayIoUMetric

__all__ = ['OccupancyMetric', 'RayIoUMetric']
