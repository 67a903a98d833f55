"""Helpers shared by the occupancy losses."""
from __future__ import annotations

import torch


def select_voxels(logits: torch.Tensor, target: torch.Tensor,
                  mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(logits[keep], target[keep])`` for ``keep = mask.bool()``; both unchanged without a mask.

    Args: ``logits (N, K)``, ``target (N,)``, ``mask (N,)`` bool or float (non-zero = supervised).
    """
    if mask is None:
        return logits, target
    keep = mask.bool()
    return logits[keep], target[keep]
