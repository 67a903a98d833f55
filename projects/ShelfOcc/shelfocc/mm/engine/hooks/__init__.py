"""Registered hooks (``mmdet3d.registry.HOOKS``)."""
from shelfocc.mm.engine.hooks.bev_vis_hook import ShelfOccBEVVisHook
from shelfocc.mm.engine.hooks.label_quality_hook import ShelfOccLabelQualityHook
from shelfocc.mm.engine.hooks.save_predictions_hook import ShelfOccSavePredictionsHook

__all__ = ['ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook', 'ShelfOccSavePredictionsHook']
