"""Evaluation: mmengine metrics wrapping the pure functions of :mod:`shelfocc.core.metrics` and
:mod:`shelfocc.core.rayiou`."""
from .metrics import OccupancyMetric, RayIoUMetric

__all__ = ['OccupancyMetric', 'RayIoUMetric']
