"""Tracks of moving objects across frames, and rigid registration of their points (issue 9 part 3, core).

* :func:`assign` solves the rectangular linear assignment problem (Hungarian / Kuhn-Munkres with
  potentials, ``O(n^2 m)``); pairs whose cost is ``inf`` (outside the gate) are never matched.
* :func:`associate` links per-frame detections (centroid, class group, time) into tracks: each track
  predicts its centroid at the frame's time with constant velocity fitted to its last observations, a
  detection is a candidate within ``gate_abs + gate_rel * |dt|`` metres of the prediction and of the
  same group, and the candidates are matched by :func:`assign` on the distances. A track not matched
  for more than ``max_gap`` seconds ends; an unmatched detection starts a track.
* :func:`kabsch` is the least-squares rigid transform between matched point sets (full 3D or a
  rotation about z only: a road user's yaw); :func:`icp` refines an initial transform by iterated
  closest points (neighbours within the pair distance from a uniform grid over the target, compiled).

Frames: everything in the global frame of the sequence (metres, seconds). Pure numpy / numba, no file I/O.
The label engine's tracked accumulation (:mod:`shelfocc.labelgen.tracking`) uses it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost matching of rows to columns of a ``(R, C)`` cost matrix; ``inf`` forbids a pair.

    Returns ``(rows, cols)`` int64 arrays of the matched pairs (each row and column at most once), the
    largest number of finite pairs at the least total cost.
    """
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2:
        raise ValueError(f'cost must be 2-D, got shape {cost.shape}')
    transposed = cost.shape[0] > cost.shape[1]
    c = cost.T if transposed else cost
    n, m = c.shape
    if n == 0 or m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    finite = np.isfinite(c)
    big = (np.abs(c[finite]).sum() + 1.0) * (n + 1) if finite.any() else 1.0
    a = np.where(finite, c, big)  # forbidden pairs cost more than any all-finite matching
    # Jonker-Volgenant style shortest augmenting paths with potentials u (rows), v (columns); 1-based
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    p = np.zeros(m + 1, np.int64)     # p[j]: row matched to column j (0: none)
    way = np.zeros(m + 1, np.int64)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = a[i0 - 1] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    cols = np.flatnonzero(p[1:] > 0)
    rows = p[1:][cols] - 1
    ok = finite[rows, cols]
    rows, cols = rows[ok], cols[ok]
    if transposed:
        rows, cols = cols, rows
    order = np.argsort(rows)
    return rows[order].astype(np.int64), cols[order].astype(np.int64)


@dataclass
class Detection:
    """One object in one frame."""
    time: float             #: seconds
    centroid: np.ndarray    #: (3,) float64 global
    group: int = 0          #: class group (only the same group is associated)


def predict(times: list, centroids: list, t: float, history: int = 4) -> tuple[np.ndarray, bool]:
    """A track's centroid at time ``t``: the least-squares line through its last ``history`` observations
    (constant velocity; a single wrong detection, such as a merged mask, bends it less than a two-point
    difference would). Returns ``(prediction (3,), whether a velocity was estimated)``."""
    tt = np.asarray(times[-history:], np.float64)
    cc = np.asarray(centroids[-history:], np.float64)
    if len(tt) < 2 or np.ptp(tt) <= 0:
        return cc[-1], False
    tm, cm = tt.mean(), cc.mean(0)
    vel = ((tt - tm)[:, None] * (cc - cm)).sum(0) / ((tt - tm) ** 2).sum()
    return cm + vel * (t - tm), True


def associate(frames: list, gate_abs: float = 2.0, gate_rel: float = 1.0, max_gap: float = 1.5,
              max_speed: float = 20.0, history: int = 4, ambiguity: float | None = None) -> list | tuple:
    """Track ids of the detections of a sequence.

    Args:
        frames: per frame (in time order) a list of :class:`Detection`.
        gate_abs, gate_rel: a detection is a candidate for a track within ``gate_abs + gate_rel * dt``
            metres of the track's constant-velocity prediction (:func:`predict`; ``dt``: seconds since its last
            observation); a track seen once has no velocity yet and gates at ``gate_abs + max_speed * dt``.
        max_gap: a track unobserved for longer than this (s) ends (an occlusion shorter than it is bridged).
        max_speed: m/s, the gate of a track seen once.
        history: observations the velocity is fitted to.
        ambiguity: with a value (m), also say which matches are ambiguous: another candidate of the same
            track (a second detection) or of the same detection (a second track) lies within the gate and
            less than ``ambiguity`` metres farther than the match (crossing paths, a merged mask).

    Returns:
        per frame a list of ``int`` track ids (0, 1, ...) parallel to the detections; with ``ambiguity``
        ``(ids, flags)``, ``flags`` per frame a list of ``bool`` (True: the match is ambiguous; a detection
        that starts a track is never ambiguous).
    """
    tracks: list[dict] = []  # {'t': [times], 'c': [centroids], 'g': group}
    out, flags = [], []
    for dets in frames:
        ids = [-1] * len(dets)
        amb = [False] * len(dets)
        if dets:
            t = dets[0].time
            live = [k for k, tr in enumerate(tracks) if t - tr['t'][-1] <= max_gap]
            cost = np.full((len(live), len(dets)), np.inf)
            for r, k in enumerate(live):
                tr = tracks[k]
                dt = t - tr['t'][-1]
                pred, has_vel = predict(tr['t'], tr['c'], t, history)
                gate = gate_abs + (gate_rel if has_vel else max_speed) * dt
                for col, d in enumerate(dets):
                    if d.group != tr['g']:
                        continue
                    dist = float(np.linalg.norm(np.asarray(d.centroid, np.float64) - pred))
                    if dist <= gate:
                        cost[r, col] = dist
            rows, cols = assign(cost)
            for r, col in zip(rows, cols):
                if ambiguity is not None:
                    near = cost[r, col] + float(ambiguity)
                    amb[col] = bool((np.delete(cost[r], col) < near).any() or (np.delete(cost[:, col], r) < near).any())
                k = live[r]
                tracks[k]['t'].append(dets[col].time)
                tracks[k]['c'].append(np.asarray(dets[col].centroid, np.float64))
                ids[col] = k
            for col, d in enumerate(dets):
                if ids[col] < 0:
                    tracks.append({'t': [d.time], 'c': [np.asarray(d.centroid, np.float64)], 'g': d.group})
                    ids[col] = len(tracks) - 1
        out.append(ids)
        flags.append(amb)
    return out if ambiguity is None else (out, flags)


def kabsch(src: np.ndarray, dst: np.ndarray, yaw_only: bool = False) -> np.ndarray:
    """``(4, 4)`` rigid transform ``T`` minimising ``sum |T src_i - dst_i|^2`` over matched ``(N, 3)`` points;
    with ``yaw_only`` the rotation is about z (a road user on the ground)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f'need matched (N >= 3, 3) point sets, got {src.shape} and {dst.shape}')
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    r = np.eye(3)
    if yaw_only:
        h = a[:, :2].T @ b[:, :2]
        ang = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
        c, s = np.cos(ang), np.sin(ang)
        r[:2, :2] = [[c, -s], [s, c]]
    else:
        uu, _, vt = np.linalg.svd(a.T @ b)
        d = np.sign(np.linalg.det(vt.T @ uu.T))
        r = vt.T @ np.diag([1.0, 1.0, d]) @ uu.T
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = md - r @ ms
    return t


#: cells of a :class:`_CellGrid` up to which it keeps a table of where each cell's points start
_MAX_TABLE_CELLS = 1 << 22


class _CellGrid:
    """A uniform grid of ``radius``-sized cells over ``(M, 3)`` points, sorted by cell, for
    :meth:`nearest`: built once per point set (ICP's target), searched by every iteration. Where the grid
    has at most ``_MAX_TABLE_CELLS`` cells, a table of each cell's first point replaces the binary search
    of every cell visited (the same points in the same order: the same answers)."""

    def __init__(self, dst: np.ndarray, radius: float):
        self.radius = float(radius)
        self.cell = cell = max(self.radius, 1e-6)
        self.lo = dst.min(0) - cell
        self.dims = np.floor((dst.max(0) - self.lo) / cell).astype(np.int64) + 2
        c = np.floor((dst - self.lo) / cell).astype(np.int64)
        keys = (c[:, 0] * self.dims[1] + c[:, 1]) * self.dims[2] + c[:, 2]
        self.order = np.argsort(keys, kind='stable')
        self.dst = np.ascontiguousarray(dst[self.order])
        self.keys = keys[self.order]
        n_cells = int(np.prod(self.dims))
        self.starts = (np.searchsorted(self.keys, np.arange(n_cells + 1)) if n_cells <= _MAX_TABLE_CELLS
                       else np.zeros(0, np.int64))

    def nearest(self, src: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`_nearest`."""
        return _grid_nearest(np.ascontiguousarray(src), self.dst, self.keys, self.order, self.lo, self.dims,
                             self.cell, self.radius, self.starts)


def _nearest(src: np.ndarray, dst: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest ``dst`` point of each ``src`` point among those within ``radius`` (a uniform grid of
    ``radius``-sized cells over ``dst``, the 27 cells around each point searched): ``(index (N,) int64, -1
    where none; distance (N,) float64, inf where none)``."""
    return _CellGrid(dst, radius).nearest(src)


@nb.njit(cache=True)
def _grid_nearest(src, dst, keys, order, lo, dims, cell, radius, starts):
    n = src.shape[0]
    idx = np.full(n, -1, np.int64)
    dist = np.full(n, np.inf)
    r2 = radius * radius
    table = starts.shape[0] > 0
    for i in range(n):
        cx = int(np.floor((src[i, 0] - lo[0]) / cell))
        cy = int(np.floor((src[i, 1] - lo[1]) / cell))
        cz = int(np.floor((src[i, 2] - lo[2]) / cell))
        best, bj = np.inf, -1
        for x in range(cx - 1, cx + 2):
            if x < 0 or x >= dims[0]:
                continue
            for y in range(cy - 1, cy + 2):
                if y < 0 or y >= dims[1]:
                    continue
                for z in range(cz - 1, cz + 2):
                    if z < 0 or z >= dims[2]:
                        continue
                    k = (x * dims[1] + y) * dims[2] + z
                    if table:
                        j, j_end = starts[k], starts[k + 1]
                    else:
                        j, j_end = np.searchsorted(keys, k), keys.shape[0]
                    while j < j_end and keys[j] == k:
                        d2 = ((src[i, 0] - dst[j, 0]) ** 2 + (src[i, 1] - dst[j, 1]) ** 2
                              + (src[i, 2] - dst[j, 2]) ** 2)
                        if d2 < best or (d2 == best and order[j] < bj):
                            best, bj = d2, order[j]
                        j += 1
        if best <= r2:
            idx[i], dist[i] = bj, np.sqrt(best)
    return idx, dist


@dataclass
class ICPResult:
    transform: np.ndarray  #: (4, 4) src -> dst
    rmse: float            #: of the inlier pairs at the end
    inliers: float         #: share of src points within ``max_dist`` of dst at the end
    converged: bool


def icp(src: np.ndarray, dst: np.ndarray, init: np.ndarray | None = None, max_dist: float = 1.0,
        iterations: int = 30, tol: float = 1e-6, yaw_only: bool = True, min_inliers: float = 0.5) -> ICPResult:
    """Point-to-point ICP of ``(N, 3)`` ``src`` onto ``(M, 3)`` ``dst`` from ``init`` (default identity).

    Converged: the rmse changed by less than ``tol`` and at least ``min_inliers`` of ``src`` lie within
    ``max_dist`` of ``dst``.
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    t = np.eye(4) if init is None else np.asarray(init, np.float64).copy()
    prev = np.inf
    rmse, share = np.inf, 0.0
    if len(dst) == 0:
        raise ValueError('icp: dst has no points')
    grid = _CellGrid(dst, max_dist)  # the target's grid: the same for every iteration
    for _ in range(int(iterations)):
        moved = src @ t[:3, :3].T + t[:3, 3]
        idx, dist = grid.nearest(moved)
        ok = dist <= max_dist
        share = float(ok.mean()) if len(ok) else 0.0
        if ok.sum() < 3:
            return ICPResult(t, float('inf'), share, False)
        t = kabsch(src[ok], dst[idx[ok]], yaw_only=yaw_only)
        moved = src[ok] @ t[:3, :3].T + t[:3, 3]
        rmse = float(np.sqrt(((moved - dst[idx[ok]]) ** 2).sum(1).mean()))
        if abs(prev - rmse) < tol:
            return ICPResult(t, rmse, share, share >= min_inliers)
        prev = rmse
    return ICPResult(t, rmse, share, False)
