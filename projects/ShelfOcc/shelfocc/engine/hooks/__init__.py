"""Registered hooks (``mmdet3d.registry.HOOKS``)."""
from .bev_vis_hook import ShelfOccBEVVisHook, bev_image
from .label_quality_hook import ShelfOccLabelQualityHook, evaluate_label_roots
from .save_predictions_hook import ShelfOccSavePredictionsHook

__all__ = ['ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook', 'ShelfOccSavePredictionsHook',
           'bev_image', 'evaluate_label_roots']
