"""Registered models of the ShelfOcc plugin: the reference occupancy network and losses."""
from shelfocc.mm.models.bev_encoder import ShelfOccBEVEncoder
from shelfocc.mm.models.losses import ShelfOccCrossEntropyLoss, ShelfOccLovaszLoss, ShelfOccSceneClassAffinityLoss
from shelfocc.mm.models.occ_head import ShelfOccChannelToHeightHead
from shelfocc.mm.models.shelfocc_net import ShelfOccNet
from shelfocc.mm.models.view_transform import ShelfOccLSSViewTransform

__all__ = ['ShelfOccNet', 'ShelfOccLSSViewTransform', 'ShelfOccBEVEncoder',
           'ShelfOccChannelToHeightHead', 'ShelfOccCrossEntropyLoss',
           'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss']
