"""Engine extensions: hooks."""
from .hooks import ShelfOccBEVVisHook, ShelfOccLabelQualityHook, ShelfOccSavePredictionsHook

__all__ = ['ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook', 'ShelfOccSavePredictionsHook']
