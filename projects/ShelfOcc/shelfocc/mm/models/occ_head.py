"""``ShelfOccChannelToHeightHead``: FlashOcc's channel-to-height occupancy head."""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule


@MODELS.register_module()
class ShelfOccChannelToHeightHead(BaseModule):
    """BEV features ``(B, C, X', Y')`` -> voxel logits ``(B, X, Y, Z, K)``.

    A 3x3 conv, an optional bilinear upsampling to the label grid's ``(X, Y)``, and a 1x1 conv to
    ``Z * K`` channels, viewed as ``(Z, K)``: ``Z`` heights of ``K`` class scores per BEV cell.

    Args:
        in_channels: BEV channels.
        grid_shape: ``(X, Y, Z)`` label grid.
        num_classes: ``K`` (Occ3D: 18 with free).
        mid_channels: channels of the 3x3 conv.
        upsample_logits: apply the 1x1 layers at the BEV resolution and upsample the logits
            (bilinear) instead of the features: about 4x cheaper for 2x upsampling, coarser edges.
    """

    def __init__(self, in_channels, grid_shape=(200, 200, 16), num_classes=18, mid_channels=None,
                 upsample_logits=False, init_cfg=None):
        super().__init__(init_cfg=init_cfg)
        self.grid_shape = tuple(int(v) for v in grid_shape)
        self.num_classes = num_classes
        self.upsample_logits = upsample_logits
        mid = mid_channels or in_channels
        self.conv = nn.Sequential(nn.Conv2d(in_channels, mid, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(mid), nn.ReLU(inplace=True))
        self.predicter = nn.Sequential(nn.Conv2d(mid, mid * 2, 1), nn.Softplus(),
                                       nn.Conv2d(mid * 2, self.grid_shape[2] * num_classes, 1))

    def forward(self, bev: torch.Tensor) -> torch.Tensor:
        x = self.conv(bev)
        nx, ny, nz = self.grid_shape
        resize = tuple(x.shape[-2:]) != (nx, ny)
        if resize and not self.upsample_logits:
            x = F.interpolate(x, size=(nx, ny), mode='bilinear', align_corners=False)
        x = self.predicter(x)                                          # (B, Z*K, X', Y')
        if resize and self.upsample_logits:
            x = F.interpolate(x, size=(nx, ny), mode='bilinear', align_corners=False)
        b = x.shape[0]
        return x.view(b, nz, self.num_classes, nx, ny).permute(0, 3, 4, 1, 2).contiguous()
