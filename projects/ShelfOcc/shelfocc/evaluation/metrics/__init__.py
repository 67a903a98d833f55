"""Registered metrics (``mmdet3d.registry.METRICS``)."""
from .occupancy_metric import OccupancyMetric
from .rayiou_metric import RayIoUMetric

__all__ = ['OccupancyMetric', 'RayIoUMetric']
