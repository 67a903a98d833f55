"""Per-voxel class voting: majority vote with minority-class priority (step 6).

Points vote for their voxel with their class. Rule, in order:

1. **Priority**: the first class of the ``priority`` list that holds at least ``min_share`` of
   the voxel's points (and at least one point) wins. Small, rare classes (a cone standing on the
   road, a pedestrian beside a wall) share their voxels with the bulk classes around them, whose
   points outnumber theirs, more so when many frames are accumulated.
2. Otherwise the **weighted majority** ``argmax_c (count_c * weight_c)``; ties go to the class with
   the larger weight, then to the lower class id.

Voxels with fewer than ``min_points`` points (or none) are free (17).
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import FREE, NUM_SEMANTIC, OCC3D_CLASSES


def weight_vector(class_weights: dict | None) -> np.ndarray:
    """``(17,) float64`` weights from a ``{class name: weight}`` dict (others weigh 1)."""
    w = np.ones(NUM_SEMANTIC, dtype=np.float64)
    for name, val in (class_weights or {}).items():
        w[OCC3D_CLASSES.index(name)] = float(val)
    return w


def class_histogram(flat_idx: np.ndarray, labels: np.ndarray, num_voxels: int) -> np.ndarray:
    """``(num_voxels, 17) int32`` per-voxel class counts of points.

    Args:
        flat_idx: ``(N,) int64`` flat voxel index of each point (all in range).
        labels: ``(N,)`` integer class ids 0..16.
    """
    flat_idx = np.asarray(flat_idx, dtype=np.int64)
    labels = np.asarray(labels)
    if flat_idx.shape != labels.shape:
        raise ValueError(f'flat_idx {flat_idx.shape} and labels {labels.shape} differ')
    if labels.size and (labels.min() < 0 or labels.max() >= NUM_SEMANTIC):
        raise ValueError('labels must be class ids 0..16')
    hist = np.bincount(flat_idx * NUM_SEMANTIC + labels.astype(np.int64),
                       minlength=num_voxels * NUM_SEMANTIC)
    return hist.reshape(num_voxels, NUM_SEMANTIC).astype(np.int32, copy=False)


@nb.njit(cache=True)
def _vote(hist, weights, min_points, priority, min_share, out):
    order = np.argsort(-weights, kind='mergesort')  # tie-break: larger weight, then lower id
    for v in range(hist.shape[0]):
        total = 0
        for c in range(hist.shape[1]):
            total += hist[v, c]
        if total == 0 or total < min_points:
            continue
        best = -1
        need = max(1.0, min_share * total)
        for k in range(priority.shape[0]):
            if hist[v, priority[k]] >= need:
                best = priority[k]
                break
        if best < 0:
            best_score = -1.0
            for k in range(order.shape[0]):
                c = order[k]
                s = hist[v, c] * weights[c]
                if hist[v, c] > 0 and s > best_score:
                    best_score = s
                    best = c
        out[v] = best


def vote(hist: np.ndarray, weights: np.ndarray | None = None, min_points: int = 1, priority: ArrayLike = (),
         min_share: float = 0.0) -> np.ndarray:
    """Winning class per voxel (see the module docstring for the rule).

    Args:
        hist: ``(V, 17)`` integer class counts.
        weights: ``(17,)`` positive class weights (default all 1: plain majority vote).
        min_points: voxels with fewer points are free.
        priority: class ids, highest priority first (empty: no priority step).
        min_share: share of a voxel's points a priority class needs, in [0, 1].

    Returns:
        ``(V,) uint8`` class ids, 17 where free.
    """
    hist = np.ascontiguousarray(hist)
    if hist.ndim != 2 or hist.shape[1] != NUM_SEMANTIC:
        raise ValueError(f'hist must be (V, {NUM_SEMANTIC}), got {hist.shape}')
    w = np.ones(NUM_SEMANTIC) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (NUM_SEMANTIC,) or np.any(w <= 0):
        raise ValueError('weights must be 17 positive numbers')
    prio = np.asarray(priority, dtype=np.int64).reshape(-1)
    if prio.size and (prio.min() < 0 or prio.max() >= NUM_SEMANTIC):
        raise ValueError('priority must hold class ids 0..16')
    if not 0.0 <= min_share <= 1.0:
        raise ValueError(f'min_share must lie in [0, 1], got {min_share}')
    out = np.full(hist.shape[0], FREE, dtype=np.uint8)
    _vote(hist, w, max(int(min_points), 1), prio, float(min_share), out)
    return out
