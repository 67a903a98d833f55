"""``ShelfOccNet``: a compact camera occupancy network (FlashOcc-style) in plain PyTorch.

images ``(B, N, 3, H, W)`` -> mmdet backbone + neck -> ``ShelfOccLSSViewTransform`` (depth
distribution lift, BEV sum pooling) -> ``ShelfOccBEVEncoder`` -> ``ShelfOccChannelToHeightHead`` ->
voxel logits ``(B, X, Y, Z, K)``; trained with the configured losses on the voxels of
``gt_occ.mask_train`` and predicting ``pred_occ.semantics`` ``(X, Y, Z) uint8``.
"""
from __future__ import annotations

import numpy as np
import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModel
from mmengine.structures import BaseDataElement


def _stack_meta(data_samples, key: str, shape, device) -> torch.Tensor:
    """``(B, N, *shape) float32`` tensor of a per-view metainfo entry of every sample."""
    out = []
    for ds in data_samples:
        if key not in ds.metainfo:
            raise KeyError(f'data sample {ds.metainfo.get("token", "?")!r} lacks metainfo {key!r}; '
                           f'add it to PackShelfOccInputs.meta_keys')
        mats = [np.asarray(m, dtype=np.float64)[:shape[0], :shape[1]] for m in ds.metainfo[key]]
        out.append(np.stack(mats))
    return torch.as_tensor(np.stack(out), dtype=torch.float32, device=device)


@MODELS.register_module()
class ShelfOccNet(BaseModel):
    """Camera-only occupancy network.

    Args:
        img_backbone, img_neck: mmdet configs (e.g. ``ResNet`` and ``FPN``); the neck output
            ``neck_out_index`` (stride ``view_transform.downsample``) is lifted.
        view_transform, bev_encoder, occ_head: configs of the ShelfOcc modules.
        losses: ``{name: loss cfg}``; each loss gets ``(logits (M, K), target (M,), mask (M,))`` and
            is reported as ``loss_<name>``.
        use_mask: supervise only ``gt_occ.mask_train`` voxels (False: all voxels).
        depth_loss_weight: weight of the optional auxiliary depth loss: cross-entropy of the lift's
            depth distribution against the bin of ``gt_occ.gt_depth`` (``LoadShelfOccDepth``,
            from the foundation-model depth caches) on cells with a target; 0 disables it.
        data_preprocessor: usually ``Det3DDataPreprocessor`` with the image mean/std.
    """

    def __init__(self, img_backbone, img_neck, view_transform, bev_encoder, occ_head, losses,
                 neck_out_index=0, use_mask=True, depth_loss_weight=0.0, data_preprocessor=None,
                 init_cfg=None):
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        self.img_backbone = MODELS.build(img_backbone)
        self.img_neck = MODELS.build(img_neck)
        self.view_transform = MODELS.build(view_transform)
        self.bev_encoder = MODELS.build(bev_encoder)
        self.occ_head = MODELS.build(occ_head)
        self.losses = torch.nn.ModuleDict({k: MODELS.build(v) for k, v in losses.items()})
        self.neck_out_index = neck_out_index
        self.use_mask = use_mask
        self.depth_loss_weight = depth_loss_weight

    def extract_img_feat(self, imgs: torch.Tensor) -> torch.Tensor:
        """``(B, N, 3, H, W) -> (B, N, C, h, w)``."""
        b, n = imgs.shape[:2]
        x = self.img_backbone(imgs.flatten(0, 1))
        x = self.img_neck(x)
        if isinstance(x, (list, tuple)):
            x = x[self.neck_out_index]
        return x.view(b, n, *x.shape[1:])

    def occ_logits(self, imgs: torch.Tensor, data_samples: list, return_depth: bool = False
                   ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Voxel logits ``(B, X, Y, Z, K)`` (and the depth distribution ``(B, N, D, h, w)``)."""
        feats = self.extract_img_feat(imgs)
        cam2img = _stack_meta(data_samples, 'cam2img', (3, 3), imgs.device)
        cam2grid = _stack_meta(data_samples, 'cam2grid', (4, 4), imgs.device)
        bev, depth = self.view_transform(feats, cam2img, cam2grid)
        logits = self.occ_head(self.bev_encoder(bev))
        return (logits, depth) if return_depth else logits

    def forward(self, inputs: dict, data_samples: list | None = None, mode: str = 'tensor'
                ) -> dict | list | torch.Tensor:
        imgs = inputs['imgs']
        if mode == 'loss':
            logits, depth = self.occ_logits(imgs, data_samples, return_depth=True)
            losses = self.loss(logits, data_samples)
            if self.depth_loss_weight > 0:
                losses['loss_depth'] = self.depth_loss(depth, data_samples)
            return losses
        logits = self.occ_logits(imgs, data_samples)
        if mode == 'predict':
            return self.predict(logits, data_samples)
        return logits

    def loss(self, logits: torch.Tensor, data_samples: list) -> dict:
        k = logits.shape[-1]
        target = torch.stack([ds.gt_occ.voxel_semantics for ds in data_samples]).long().reshape(-1)
        if target.numel() and (target.min() < 0 or target.max() >= k):
            raise ValueError(f'voxel labels outside 0..{k - 1} in batch '
                             f'{[ds.metainfo.get("token") for ds in data_samples]}')
        flat = logits.reshape(-1, k)
        if self.use_mask:
            # gather the supervised voxels once: every loss then works on (M, K), M << B*X*Y*Z
            mask = torch.stack([ds.gt_occ.mask_train for ds in data_samples]).bool().reshape(-1)
            flat, target = flat[mask], target[mask]
        return {f'loss_{name}': fn(flat, target) for name, fn in self.losses.items()}

    def depth_loss(self, depth: torch.Tensor, data_samples: list) -> torch.Tensor:
        """``depth_loss_weight`` x mean ``-log p(bin of the target depth)`` over cells with one."""
        if not all('gt_depth' in ds.gt_occ for ds in data_samples):
            raise KeyError('depth_loss_weight > 0 needs gt_occ.gt_depth: add LoadShelfOccDepth '
                           'to the training pipeline')
        target = torch.stack([ds.gt_occ.gt_depth for ds in data_samples]).to(depth)  # (B,N,h,w)
        if target.shape[-2:] != depth.shape[-2:]:
            raise ValueError(f'gt_depth cells {tuple(target.shape[-2:])} != depth map '
                             f'{tuple(depth.shape[-2:])}: LoadShelfOccDepth.downsample must match')
        values = self.view_transform.depth_values
        step = float(values[1] - values[0]) if len(values) > 1 else 1.0
        bins = torch.floor((target - (float(values[0]) - step / 2)) / step).long()
        valid = (target > 0) & (bins >= 0) & (bins < len(values))
        if not valid.any():
            return depth.sum() * 0.0
        p = depth.permute(0, 1, 3, 4, 2)[valid]                                      # (M, D)
        nll = -torch.log(p.gather(1, bins[valid][:, None]).clamp_min(1e-6))
        return self.depth_loss_weight * nll.mean()

    def predict(self, logits: torch.Tensor, data_samples: list) -> list:
        pred = logits.argmax(dim=-1).to(torch.uint8)
        for ds, p in zip(data_samples, pred):
            ds.pred_occ = BaseDataElement(semantics=p)
        return data_samples
