"""Registered hooks (``mmdet3d.registry.HOOKS``)."""
from shelfocc.mm.engine.hooks.bev_vis_hook import ShelfOccBEVVisHook, bev_image
from shelfocc.mm.engine.hooks.label_quality_hook import ShelfOccLabelQualityHook, evaluate_label_roots
from shelfocc.mm.engine.hooks.save_predictions_hook import ShelfOccSavePredictionsHook

__all__ = ['ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook', 'ShelfOccSavePredictionsHook',
           'bev_image', 'evaluate_label_roots']
