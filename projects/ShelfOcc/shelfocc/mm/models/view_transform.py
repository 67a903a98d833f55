"""``ShelfOccLSSViewTransform``: lift image features with a depth distribution, splat them to BEV.

Lift-Splat-Shoot in plain PyTorch (no custom ops). For every feature pixel of every camera a
depth net predicts a categorical depth distribution over ``D`` bins and a context vector; their
outer product is a frustum of ``D x h x w`` features, which are placed at the 3D points
``cam2grid @ (d * cam2img^-1 [u, v, 1])`` (``u, v`` = feature-pixel centres in image pixels,
continuous convention, pixel ``c`` covers ``[c, c + 1)``) and summed per BEV cell with
``index_add_`` ("voxel pooling"; all heights of a column go into one cell, as FlashOcc does).
"""
from __future__ import annotations

import torch
import torch.nn as nn
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule


@MODELS.register_module()
class ShelfOccLSSViewTransform(BaseModule):
    """Depth-distribution lift + BEV sum pooling.

    Args:
        in_channels: channels of the image feature map.
        out_channels: BEV feature channels ``C_bev``.
        depth_bins: ``(d_min, d_max, step)`` in metres; bin centres ``d_min + (k + 0.5) * step``.
        downsample: image-to-feature stride.
        pc_range: ``(x0, y0, z0, x1, y1, z1)`` of the BEV volume in the grid (keyframe ego) frame.
        bev_size: ``(X, Y)`` BEV cells.
        mid_channels: hidden channels of the depth net.
    """

    def __init__(self, in_channels, out_channels, depth_bins=(1.0, 45.0, 1.0), downsample=16,
                 pc_range=(-40.0, -40.0, -1.0, 40.0, 40.0, 5.4), bev_size=(100, 100),
                 mid_channels=None, init_cfg=None):
        super().__init__(init_cfg=init_cfg)
        d0, d1, step = depth_bins
        self.register_buffer('depth_values', torch.arange(d0 + step / 2, d1, step), persistent=False)
        self.num_depth = int(self.depth_values.numel())
        self.out_channels = out_channels
        self.downsample = downsample
        self.pc_range = tuple(float(v) for v in pc_range)
        self.bev_size = tuple(int(v) for v in bev_size)
        mid = mid_channels or in_channels
        self.depth_net = nn.Sequential(
            nn.Conv2d(in_channels, mid, 3, padding=1, bias=False), nn.BatchNorm2d(mid),
            nn.ReLU(inplace=True), nn.Conv2d(mid, self.num_depth + out_channels, 1))

    def frustum_points(self, cam2img: torch.Tensor, cam2grid: torch.Tensor, h: int, w: int) -> torch.Tensor:
        """``(B, N, D, h, w, 3)`` grid-frame points of the frustum.

        Args:
            cam2img: ``(B, N, 3, 3)`` intrinsics of the network input images.
            cam2grid: ``(B, N, 4, 4)`` camera to grid frame.
        """
        dev, dt = cam2img.device, cam2img.dtype
        s = self.downsample
        v = (torch.arange(h, device=dev, dtype=dt) + 0.5) * s
        u = (torch.arange(w, device=dev, dtype=dt) + 0.5) * s
        vv, uu = torch.meshgrid(v, u, indexing='ij')
        pix = torch.stack([uu, vv, torch.ones_like(uu)], -1)                         # (h, w, 3)
        rays = torch.einsum('bnij,hwj->bnhwi', torch.linalg.inv(cam2img), pix)       # (B,N,h,w,3)
        d = self.depth_values.to(dev, dt)
        pts = rays[:, :, None] * d[None, None, :, None, None, None]                  # (B,N,D,h,w,3)
        rot, trans = cam2grid[..., :3, :3], cam2grid[..., :3, 3]
        return torch.einsum('bnij,bndhwj->bndhwi', rot, pts) + trans[:, :, None, None, None]

    def splat(self, feats: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """Sum ``feats (B, N, D, h, w, C)`` into ``(B, C, X, Y)`` BEV cells at ``points``."""
        b, c = feats.shape[0], feats.shape[-1]
        nx, ny = self.bev_size
        x0, y0, z0, x1, y1, z1 = self.pc_range
        ix = torch.floor((points[..., 0] - x0) / ((x1 - x0) / nx)).long()
        iy = torch.floor((points[..., 1] - y0) / ((y1 - y0) / ny)).long()
        z = points[..., 2]
        keep = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny) & (z >= z0) & (z < z1)
        batch = torch.arange(b, device=feats.device).view(b, 1, 1, 1, 1).expand_as(ix)
        flat = (batch * nx + ix) * ny + iy
        out = feats.new_zeros(b * nx * ny, c)
        out.index_add_(0, flat[keep], feats[keep])
        return out.view(b, nx, ny, c).permute(0, 3, 1, 2).contiguous()

    def forward(self, img_feats: torch.Tensor, cam2img: torch.Tensor, cam2grid: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Args:
            img_feats: ``(B, N, C_in, h, w)``.
            cam2img: ``(B, N, 3, 3)``; cam2grid: ``(B, N, 4, 4)`` (float32).

        Returns:
            ``(bev (B, C_bev, X, Y), depth (B, N, D, h, w) probabilities)``.
        """
        b, n, cin, h, w = img_feats.shape
        x = self.depth_net(img_feats.reshape(b * n, cin, h, w))
        depth = x[:, :self.num_depth].softmax(dim=1)
        ctx = x[:, self.num_depth:]
        vol = depth.unsqueeze(1) * ctx.unsqueeze(2)                                  # (BN,C,D,h,w)
        vol = vol.view(b, n, self.out_channels, self.num_depth, h, w).permute(0, 1, 3, 4, 5, 2)
        pts = self.frustum_points(cam2img, cam2grid, h, w)
        bev = self.splat(vol, pts)
        return bev, depth.view(b, n, self.num_depth, h, w)
