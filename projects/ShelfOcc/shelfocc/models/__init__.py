"""Registered models of the ShelfOcc plugin: the reference occupancy network and losses."""
from .bev_encoder import ShelfOccBEVEncoder
from .losses import ShelfOccCrossEntropyLoss, ShelfOccLovaszLoss, ShelfOccSceneClassAffinityLoss
from .occ_head import ShelfOccChannelToHeightHead
from .shelfocc_net import ShelfOccNet
from .view_transform import ShelfOccLSSViewTransform

__all__ = ['ShelfOccNet', 'ShelfOccLSSViewTransform', 'ShelfOccBEVEncoder',
           'ShelfOccChannelToHeightHead', 'ShelfOccCrossEntropyLoss',
           'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss']
