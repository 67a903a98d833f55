"""Visibility-masked voxel cross-entropy with class weights."""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet.models.losses.utils import weighted_loss
from mmdet3d.registry import MODELS


@weighted_loss
def _masked_ce(logits, target, class_weight=None):
    return F.cross_entropy(logits, target, weight=class_weight, reduction='none')


@MODELS.register_module()
class ShelfOccCrossEntropyLoss(nn.Module):
    """Cross-entropy over the voxels of a supervision mask.

    ``loss = loss_weight * sum_i m_i w_{y_i} CE_i / sum_i m_i w_{y_i}`` for ``reduction='mean'``
    (what ``F.cross_entropy(weight=w)`` does on the masked voxels), ``sum_i m_i w_{y_i} CE_i`` for
    ``'sum'``.

    Args:
        class_weight: optional per-class weights (length = number of classes, free included).
        loss_weight: global factor.
        reduction: ``'mean'`` or ``'sum'``.
    """

    def __init__(self, class_weight=None, loss_weight: float = 1.0, reduction: str = 'mean'):
        super().__init__()
        if reduction not in ('mean', 'sum'):
            raise ValueError(f"reduction must be 'mean' or 'sum', got {reduction!r}")
        self.class_weight = None if class_weight is None else list(map(float, class_weight))
        self.loss_weight = loss_weight
        self.reduction = reduction

    def forward(self, logits: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Args:
            logits: ``(N, K) float`` scores of N voxels.
            target: ``(N,) int64`` labels in ``0 .. K-1``.
            mask: optional ``(N,)`` bool/float voxel weights (the visibility mask).

        Returns:
            scalar loss (0 with a zero-sum mask, keeping the graph).
        """
        cw = None if self.class_weight is None else logits.new_tensor(self.class_weight)
        m = torch.ones_like(target, dtype=logits.dtype) if mask is None else mask.to(logits.dtype)
        w = m if cw is None else m * cw[target]
        if self.reduction == 'sum':
            return self.loss_weight * _masked_ce(logits, target, weight=m, reduction='sum',
                                                 class_weight=cw)
        denom = w.sum()
        if denom <= 0:
            return logits.sum() * 0.0
        # weight=m (CE already carries the class weight); normalise by sum of m * w_y
        return self.loss_weight * _masked_ce(logits, target, weight=m, reduction='mean',
                                             avg_factor=denom, class_weight=cw)
