"""Engine extensions: hooks and the trusted-checkpoint loader."""
from shelfocc.mm.engine.checkpoint import allow_trusted_checkpoints, use_weights_only_checkpoints
from shelfocc.mm.engine.hooks import ShelfOccBEVVisHook, ShelfOccLabelQualityHook, ShelfOccSavePredictionsHook

__all__ = ['allow_trusted_checkpoints', 'ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook',
           'ShelfOccSavePredictionsHook', 'use_weights_only_checkpoints']
