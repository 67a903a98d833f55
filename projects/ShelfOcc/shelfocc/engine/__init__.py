"""Engine extensions: hooks and the trusted-checkpoint loader."""
from .checkpoint import allow_trusted_checkpoints
from .hooks import ShelfOccBEVVisHook, ShelfOccLabelQualityHook, ShelfOccSavePredictionsHook

__all__ = ['allow_trusted_checkpoints', 'ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook',
           'ShelfOccSavePredictionsHook']
