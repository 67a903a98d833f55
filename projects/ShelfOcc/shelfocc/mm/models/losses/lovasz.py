"""Lovasz-softmax loss (Berman et al., CVPR 2018): a convex surrogate of the per-class Jaccard loss.

Per class ``c`` present in the target: errors ``e_i = |[y_i = c] - p_ic|`` sorted in decreasing
order; the loss is ``<e_sorted, g>`` where ``g`` is the gradient of the Lovasz extension of the
Jaccard loss, ``g_k = J(k) - J(k - 1)`` with ``J(k) = 1 - |G ∩ top_k'| / |G ∪ top_k|`` computed on
the sorted foreground indicator (``top_k`` = the k largest errors). Mean over present classes.
For hard (0/1) predictions it equals the mean over present classes of ``1 - IoU_c``.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet3d.registry import MODELS

from shelfocc.mm.models.losses.utils import select_voxels


def lovasz_grad(fg_sorted: torch.Tensor) -> torch.Tensor:
    """Gradient of the Lovasz extension w.r.t. sorted errors; ``fg_sorted`` ``(N,)`` float 0/1."""
    gts = fg_sorted.sum()
    inter = gts - fg_sorted.cumsum(0)
    union = gts + (1.0 - fg_sorted).cumsum(0)
    jac = 1.0 - inter / union
    if fg_sorted.numel() > 1:
        jac[1:] = jac[1:] - jac[:-1].clone()
    return jac


def lovasz_softmax_flat(prob: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Lovasz-softmax of ``prob (N, K)`` against ``target (N,) int64``, mean over present classes."""
    losses = []
    for c in torch.unique(target).tolist():
        fg = (target == c).to(prob.dtype)
        err = (fg - prob[:, c]).abs()
        err_sorted, perm = torch.sort(err, descending=True)
        losses.append(torch.dot(err_sorted, lovasz_grad(fg[perm])))
    return torch.stack(losses).mean()


@MODELS.register_module()
class ShelfOccLovaszLoss(nn.Module):
    """Lovasz-softmax over the supervised voxels.

    Args:
        loss_weight: global factor.
    """

    def __init__(self, loss_weight: float = 1.0):
        super().__init__()
        self.loss_weight = loss_weight

    def forward(self, logits: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Args: ``logits (N, K)``, ``target (N,) int64``, ``mask (N,) bool``."""
        logits, target = select_voxels(logits, target, mask)
        if target.numel() == 0:
            return logits.sum() * 0.0
        return self.loss_weight * lovasz_softmax_flat(F.softmax(logits, dim=1), target)
