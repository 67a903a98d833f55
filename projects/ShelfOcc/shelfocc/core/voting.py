"""Per-voxel class voting: majority vote with minority-class priority (step 6).

Points vote for their voxel with their class. Rule, in order:

1. **Priority**: the first class of the ``priority`` list that holds at least ``min_share`` of
   the voxel's points (and at least one point) wins. Small, rare classes (a cone standing on the
   road, a pedestrian beside a wall) share their voxels with the bulk classes around them, whose
   points outnumber theirs, more so when many frames are accumulated.
2. Otherwise the **weighted majority** ``argmax_c (count_c * weight_c)``; ties go to the class with
   the larger weight, then to the lower class id.

Voxels with fewer than ``min_points`` points (or none) are free (17, or the ``free`` id of another
class list: histograms have one column per label id up to the last non-free one,
:attr:`~shelfocc.core.classes.ClassSet.hist_width`).
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import FREE, NUM_SEMANTIC, OCC3D_NUSCENES, ClassSet


def weight_vector(class_weights: dict | None, class_set: ClassSet = OCC3D_NUSCENES, default: float = 1.0
                  ) -> np.ndarray:
    """``(K,) float64`` weights (``K = class_set.hist_width``, 17 for Occ3D-nuScenes) from a
    ``{class name: weight}`` dict (others weigh ``default``); ``KeyError`` on a name not of ``class_set``."""
    w = np.full(class_set.hist_width, float(default), dtype=np.float64)
    for name, val in (class_weights or {}).items():
        w[class_set.ids([name])[0]] = float(val)
    return w


def class_histogram(flat_idx: np.ndarray, labels: np.ndarray, num_voxels: int,
                    width: int = NUM_SEMANTIC) -> np.ndarray:
    """``(num_voxels, width) int32`` per-voxel class counts of points.

    Args:
        flat_idx: ``(N,) int64`` flat voxel index of each point (all in range).
        labels: ``(N,)`` integer class ids ``0 .. width - 1`` (Occ3D-nuScenes: 0..16).
        width: histogram columns (:attr:`~shelfocc.core.classes.ClassSet.hist_width`).
    """
    flat_idx = np.asarray(flat_idx, dtype=np.int64)
    labels = np.asarray(labels)
    if flat_idx.shape != labels.shape:
        raise ValueError(f'flat_idx {flat_idx.shape} and labels {labels.shape} differ')
    if labels.size and (labels.min() < 0 or labels.max() >= width):
        raise ValueError(f'labels must be class ids 0..{width - 1}')
    hist = np.bincount(flat_idx * width + labels.astype(np.int64), minlength=num_voxels * width)
    return hist.reshape(num_voxels, width).astype(np.int32, copy=False)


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
         min_share: float = 0.0, free: int = FREE) -> np.ndarray:
    """Winning class per voxel (see the module docstring for the rule).

    Args:
        hist: ``(V, K)`` integer class counts (Occ3D-nuScenes: ``K = 17``); a column ``free`` (a
            free id below ``K``) must be all zero.
        weights: ``(K,)`` positive class weights (default all 1: plain majority vote).
        min_points: voxels with fewer points are free.
        priority: class ids, highest priority first (empty: no priority step).
        min_share: share of a voxel's points a priority class needs, in [0, 1].
        free: label of free voxels (17 for Occ3D-nuScenes).

    Returns:
        ``(V,) uint8`` class ids, ``free`` where free.
    """
    hist = np.ascontiguousarray(hist)
    if hist.ndim != 2 or hist.shape[1] < 1:
        raise ValueError(f'hist must be (V, K), got {hist.shape}')
    k = hist.shape[1]
    if not 0 <= free <= 255 or (free < k and np.any(hist[:, free])):
        raise ValueError(f'free id {free} must lie in 0..255 and its histogram column (if any) be empty')
    w = np.ones(k) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (k,) or np.any(w <= 0):
        raise ValueError(f'weights must be {k} positive numbers, got shape {w.shape}')
    prio = np.asarray(priority, dtype=np.int64).reshape(-1)
    if prio.size and (prio.min() < 0 or prio.max() >= k or np.any(prio == free)):
        raise ValueError(f'priority must hold non-free class ids 0..{k - 1}')
    if not 0.0 <= min_share <= 1.0:
        raise ValueError(f'min_share must lie in [0, 1], got {min_share}')
    out = np.full(hist.shape[0], free, dtype=np.uint8)
    _vote(hist, w, max(int(min_points), 1), prio, float(min_share), out)
    return out
