"""Registered occupancy losses."""
from .cross_entropy import ShelfOccCrossEntropyLoss
from .lovasz import ShelfOccLovaszLoss
from .scal import ShelfOccSceneClassAffinityLoss

__all__ = ['ShelfOccCrossEntropyLoss', 'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss']
