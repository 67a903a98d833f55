"""Height-field prior of the static ground (``GroundConfig``): the ground points of each voxel-sized global
column take the column's median height, so that depth noise does not thicken the ground by a layer.

Pure numpy/numba; the z axis of the points must be the vertical (the global and ego frames of
:mod:`shelfocc.core.geometry`).
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _stable_key_order(keys, n_keys):
    """``np.argsort(keys, kind='stable')`` of keys in ``[0, n_keys)`` by a counting sort (O(N + n_keys))."""
    start = np.zeros(n_keys + 1, np.int64)
    for i in range(keys.shape[0]):
        start[keys[i] + 1] += 1
    for k in range(n_keys):
        start[k + 1] += start[k]
    order = np.empty(keys.shape[0], np.int64)
    for i in range(keys.shape[0]):
        k = keys[i]
        order[start[k]] = i
        start[k] += 1
    return order


@nb.njit(cache=True)
def _snap_groups(order, keys, z, max_offset, out_z):
    """Per run of equal ``keys[order]``: the median ``z`` of the run; members within ``max_offset`` of it
    get it."""
    n = order.shape[0]
    buf = np.empty(n, np.float64)
    i = 0
    while i < n:
        j = i + 1
        k = keys[order[i]]
        while j < n and keys[order[j]] == k:
            j += 1
        m = j - i
        zs = buf[:m]  # one buffer for every column (no allocation per column)
        for t in range(m):
            zs[t] = z[order[i + t]]
        zs.sort()
        med = zs[m // 2] if m % 2 else 0.5 * (zs[m // 2 - 1] + zs[m // 2])
        for t in range(i, j):
            r = order[t]
            if abs(z[r] - med) <= max_offset:
                out_z[r] = med
        i = j


@nb.njit(cache=True)
def _column_keys(points, idx, cell):
    """``(keys (K,) int64, number of keys)``: the column ``floor(x / cell)``, ``floor(y / cell)`` (in float64)
    of each point ``idx``, numbered in C order over the columns' bounding box."""
    k = idx.shape[0]
    cx = np.empty(k, np.int64)
    cy = np.empty(k, np.int64)
    for a in range(k):
        cx[a] = np.int64(np.floor(np.float64(points[idx[a], 0]) / cell))
        cy[a] = np.int64(np.floor(np.float64(points[idx[a], 1]) / cell))
    x0, y0, x1, y1 = cx.min(), cy.min(), cx.max(), cy.max()
    ny = y1 - y0 + 1
    keys = np.empty(k, np.int64)
    for a in range(k):
        keys[a] = (cx[a] - x0) * ny + (cy[a] - y0)
    return keys, (x1 - x0 + 1) * ny


def snap_to_column_median(points: np.ndarray, select: np.ndarray, cell: float, max_offset: float) -> np.ndarray:
    """Height-field prior: the selected points of each ``cell`` x ``cell`` column (x, y in the points'
    frame) take the median height of the column's selected points, where they lie within
    ``max_offset`` of it (a second surface further up or down, such as a ramp's upper level, keeps its own).

    Args:
        points: ``(N, 3) float32``; the z axis must be the vertical (the global and ego frames).
        select: ``(N,) bool`` points of the height field (the ground classes).
        cell: column size (m), e.g. the voxel size.
        max_offset: (m).

    Returns:
        ``(N, 3) float32`` copy of ``points`` with the new heights.
    """
    points = np.asarray(points, dtype=np.float32)
    select = np.asarray(select, dtype=bool)
    if points.ndim != 2 or points.shape[1] != 3 or select.shape != (len(points),):
        raise ValueError(f'points must be (N, 3) with an (N,) select mask, got {points.shape}, {select.shape}')
    if not (cell > 0 and max_offset >= 0):
        raise ValueError('need cell > 0 and max_offset >= 0')
    out = points.copy()
    idx = np.flatnonzero(select)
    if len(idx) == 0:
        return out
    keys, n_keys = _column_keys(points, idx, float(cell))
    # columns in point order within each column; a counting sort where the columns' span is not much larger
    # than the points (far outliers make it sparse)
    order = _stable_key_order(keys, n_keys) if n_keys <= 4 * len(keys) + 1024 else np.argsort(keys, kind='stable')
    z = points[idx, 2].astype(np.float64)
    new_z = z.copy()
    _snap_groups(order, keys, z, float(max_offset), new_z)
    out[idx, 2] = new_z.astype(np.float32)
    return out
