"""Registered occupancy losses."""
from shelfocc.mm.models.losses.cross_entropy import ShelfOccCrossEntropyLoss
from shelfocc.mm.models.losses.lovasz import ShelfOccLovaszLoss
from shelfocc.mm.models.losses.scal import ShelfOccSceneClassAffinityLoss

__all__ = ['ShelfOccCrossEntropyLoss', 'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss']
