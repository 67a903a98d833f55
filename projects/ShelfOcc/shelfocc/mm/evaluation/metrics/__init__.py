"""Registered metrics (``mmdet3d.registry.METRICS``)."""
from shelfocc.mm.evaluation.metrics.occupancy_metric import OccupancyMetric
from shelfocc.mm.evaluation.metrics.rayiou_metric import RayIoUMetric

__all__ = ['OccupancyMetric', 'RayIoUMetric']
