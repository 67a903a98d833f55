"""``ShelfOccBEVEncoder``: a small two-scale residual BEV encoder (FlashOcc/BEVDet-style)."""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule


class _Block(nn.Module):
    """Residual 3x3-3x3 block with an optional stride and projection shortcut."""

    def __init__(self, cin, cout, stride=1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.short = None
        if stride != 1 or cin != cout:
            self.short = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)), inplace=True)
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.short is None else self.short(x)), inplace=True)


@MODELS.register_module()
class ShelfOccBEVEncoder(BaseModule):
    """``(B, C_in, X, Y) -> (B, C_out, X, Y)``: stride-1 and stride-2 stages, upsample, fuse.

    Args:
        in_channels, out_channels: channels in and out.
        mid_channels: ``(c1, c2)`` channels of the two stages.
        num_blocks: ``(n1, n2)`` residual blocks per stage.
    """

    def __init__(self, in_channels, out_channels, mid_channels=(64, 128), num_blocks=(1, 2),
                 init_cfg=None):
        super().__init__(init_cfg=init_cfg)
        c1, c2 = mid_channels
        self.stage1 = nn.Sequential(_Block(in_channels, c1),
                                    *[_Block(c1, c1) for _ in range(num_blocks[0] - 1)])
        self.stage2 = nn.Sequential(_Block(c1, c2, 2), *[_Block(c2, c2) for _ in range(num_blocks[1] - 1)])
        self.fuse = nn.Sequential(nn.Conv2d(c1 + c2, out_channels, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(out_channels), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f1 = self.stage1(x)
        f2 = self.stage2(f1)
        f2 = F.interpolate(f2, size=f1.shape[-2:], mode='bilinear', align_corners=False)
        return self.fuse(torch.cat([f1, f2], dim=1))
