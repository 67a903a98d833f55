"""Scene-class affinity losses (MonoScene): geometric and semantic precision / recall / specificity.

For a class set ``c`` with predicted probability ``p_i`` and indicator target ``t_i`` over the
supervised voxels:

* precision ``P = sum p t / sum p``, recall ``R = sum p t / sum t``,
  specificity ``S = sum (1 - p)(1 - t) / sum (1 - t)``;
* loss term ``BCE(P, 1) + BCE(R, 1) + BCE(S, 1) = -log P - log R - log S``, each term only when
  its denominator is positive.

``mode='geo'``: one binary problem, ``p = 1 - p_free``, ``t = (y != free)``.
``mode='sem'``: one problem per class present in the target (free included), averaged.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from mmdet3d.registry import MODELS

from shelfocc.mm.models.losses.utils import select_voxels


def _affinity_terms(p: torch.Tensor, t: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """``-log`` precision, recall and specificity of soft prediction ``p`` vs binary ``t``."""
    loss = p.new_zeros(())
    tp = (p * t).sum()
    if p.sum() > 0:
        loss = loss - torch.log((tp / p.sum()).clamp(eps, 1.0))
    if t.sum() > 0:
        loss = loss - torch.log((tp / t.sum()).clamp(eps, 1.0))
    neg = 1.0 - t
    if neg.sum() > 0:
        spec = ((1.0 - p) * neg).sum() / neg.sum()
        loss = loss - torch.log(spec.clamp(eps, 1.0))
    return loss


def _semantic_terms(prob: torch.Tensor, target: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Per present class ``-log`` precision, recall and specificity, vectorised over classes.

    Args: ``prob (N, K)``, ``target (N,) int64``. Returns ``(C,)`` for the C classes in ``target``.
    """
    classes = torch.unique(target)
    p = prob[:, classes]                                                 # (N, C)
    t = (target[:, None] == classes[None]).to(prob.dtype)                # (N, C)
    tp = (p * t).sum(0)
    psum, tsum = p.sum(0), t.sum(0)
    neg = (1.0 - t).sum(0)
    zero = torch.zeros_like(tp)
    loss = torch.where(psum > 0, -torch.log((tp / psum.clamp_min(eps)).clamp(eps, 1.0)), zero)
    loss = loss - torch.log((tp / tsum).clamp(eps, 1.0))                 # tsum > 0: class present
    spec = ((1.0 - p) * (1.0 - t)).sum(0) / neg.clamp_min(eps)
    return loss + torch.where(neg > 0, -torch.log(spec.clamp(eps, 1.0)), zero)


@MODELS.register_module()
class ShelfOccSceneClassAffinityLoss(nn.Module):
    """MonoScene's scene-class affinity loss, geometric (``'geo'``) or semantic (``'sem'``).

    Args:
        mode: ``'geo'`` or ``'sem'``.
        free_index: label of free space (Occ3D: 17).
        loss_weight: global factor.
    """

    def __init__(self, mode: str = 'sem', free_index: int = 17, loss_weight: float = 1.0):
        super().__init__()
        if mode not in ('geo', 'sem'):
            raise ValueError(f"mode must be 'geo' or 'sem', got {mode!r}")
        self.mode = mode
        self.free_index = free_index
        self.loss_weight = loss_weight

    def forward(self, logits: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Args: ``logits (N, K)``, ``target (N,) int64``, ``mask (N,) bool`` (voxels to use)."""
        logits, target = select_voxels(logits, target, mask)
        if target.numel() == 0:
            return logits.sum() * 0.0
        prob = F.softmax(logits, dim=1)
        if self.mode == 'geo':
            p = 1.0 - prob[:, self.free_index]
            t = (target != self.free_index).to(prob.dtype)
            return self.loss_weight * _affinity_terms(p, t)
        return self.loss_weight * _semantic_terms(prob, target).mean()
