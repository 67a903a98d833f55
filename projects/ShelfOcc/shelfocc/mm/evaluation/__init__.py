"""Evaluation: mmengine metrics wrapping the pure functions of :mod:`shelfocc.core.metrics` and
:mod:`shelfocc.core.rayiou`."""
from shelfocc.mm.evaluation.metrics import OccupancyMetric, RayIoUMetric
from shelfocc.mm.evaluation.summary import format_metric_summary

__all__ = ['OccupancyMetric', 'RayIoUMetric', 'format_metric_summary']
