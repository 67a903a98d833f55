"""Rendering of LiDAR points into a camera as depth and semantic maps (the real-geometry case,
:mod:`.lidar_case`).

Each point is a disc, z-buffered: ground-class points are horizontal discs (each pixel gets the
depth of its ray's intersection with the point's horizontal plane), the others fronto-parallel
discs of constant depth. Points seen through gaps of a nearer surface are removed and small holes
filled; :func:`close_gaps` closes the gaps between LiDAR rings (the dense map a foundation model
would predict).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from shelfocc.core.classes import IGNORE, class_ids

#: radius (m) of the disc each LiDAR point covers: 0.1 m spills little into neighbouring voxels of
#: the point-voxelized GT (real-case occupied precision of the full engine on clean maps: 0.05 m
#: 76 %, 0.1 m 69 %, 0.15 m 64 %) while the maps stay dense near the car (6 px radius at 5 m)
SPLAT_RADIUS = 0.1
GROUND_IDS = tuple(class_ids(('driveable_surface', 'other_flat', 'sidewalk', 'terrain')))
#: a rendered pixel is hidden (dropped) when it lies this far behind the z-buffer of twice larger discs
HIDDEN_REL, HIDDEN_ABS = 1.15, 0.3


@nb.njit(cache=True)
def _splat(u, v, pts, lab, rad, planar, up, plane_r2, fx, fy, cx, cy, zbuf, lbuf):
    """Z-buffer discs of ``rad`` px around each projected point: constant depth, or for ``planar``
    points the depth of the pixel ray's intersection with the horizontal plane through the point
    (camera-frame normal ``up``), kept where that intersection lies within ``sqrt(plane_r2)``
    metres of the point (a horizontal disc: it does not fill the gaps between LiDAR rings)."""
    h, w = zbuf.shape
    for i in range(pts.shape[0]):
        r = rad[i]
        cu = int(np.floor(u[i]))
        cv = int(np.floor(v[i]))
        z0 = pts[i, 2]
        nd = up[0] * pts[i, 0] + up[1] * pts[i, 1] + up[2] * pts[i, 2]
        for dv in range(-r, r + 1):
            y = cv + dv
            if y < 0 or y >= h:
                continue
            ry = (y + 0.5 - cy) / fy
            for du in range(-r, r + 1):
                x = cu + du
                if x < 0 or x >= w or du * du + dv * dv > r * r + r:
                    continue
                z = z0
                if planar[i] and (du != 0 or dv != 0):
                    rx = (x + 0.5 - cx) / fx
                    den = up[0] * rx + up[1] * ry + up[2]
                    if abs(den) < 1e-9:
                        continue
                    z = nd / den
                    ddx = rx * z - pts[i, 0]
                    ddy = ry * z - pts[i, 1]
                    ddz = z - z0
                    if z <= 0 or ddx * ddx + ddy * ddy + ddz * ddz > plane_r2:
                        continue
                if z < zbuf[y, x]:
                    zbuf[y, x] = z
                    lbuf[y, x] = lab[i]


@nb.njit(cache=True)
def _fill_holes(depth, sem, min_nb):
    """One pass: an empty pixel with at least ``min_nb`` filled 8-neighbours takes the depth and
    label of the neighbour of median depth."""
    h, w = depth.shape
    out_d = depth.copy()
    out_s = sem.copy()
    ds = np.empty(8)
    ls = np.empty(8, np.uint8)
    for y in range(h):
        for x in range(w):
            if depth[y, x] > 0:
                continue
            n = 0
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    yy, xx = y + dy, x + dx
                    if (dy or dx) and 0 <= yy < h and 0 <= xx < w and depth[yy, xx] > 0:
                        ds[n] = depth[yy, xx]
                        ls[n] = sem[yy, xx]
                        n += 1
            if n >= min_nb:
                order = np.argsort(ds[:n])
                m = order[n // 2]
                out_d[y, x] = ds[m]
                out_s[y, x] = ls[m]
    return out_d, out_s


@nb.njit(cache=True)
def _close_runs(depth, sem, max_gap, out_d, out_s):
    """Along each row of ``depth``: fill runs of empty pixels of at most ``max_gap`` between two
    filled pixels, inverse depth interpolated, each half taking the label of its end."""
    h, w = depth.shape
    for y in range(h):
        last = -1
        for x in range(w):
            if depth[y, x] <= 0:
                continue
            if last >= 0 and 1 < x - last <= max_gap + 1:
                a, b = 1.0 / depth[y, last], 1.0 / depth[y, x]
                for xx in range(last + 1, x):
                    t = (xx - last) / (x - last)
                    out_d[y, xx] = 1.0 / ((1 - t) * a + t * b)
                    out_s[y, xx] = sem[y, last] if t < 0.5 else sem[y, x]
            last = x


def close_gaps(depth: np.ndarray, sem: np.ndarray, max_gap: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Depth and labels with the gaps between LiDAR rings closed (columns first, then rows): the
    dense map a foundation model would predict, used as the input of the simulated model."""
    d = np.ascontiguousarray(depth.T, dtype=np.float64)
    sm = np.ascontiguousarray(sem.T)
    od, osm = d.copy(), sm.copy()
    _close_runs(d, sm, max_gap, od, osm)
    d, sm = np.ascontiguousarray(od.T), np.ascontiguousarray(osm.T)
    od, osm = d.copy(), sm.copy()
    _close_runs(d, sm, max_gap, od, osm)
    return od.astype(np.float32), osm


def render_points(points_cam: np.ndarray, labels: np.ndarray, cam2img: np.ndarray, hw: tuple,
                  splat_radius: float = SPLAT_RADIUS, up: np.ndarray | None = None, ground_radius: float = 0.2,
                  max_radius_px: int = 8, hole_passes: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(depth (H, W) float32, semantics (H, W) uint8)`` of camera-frame points (see module doc).

    ``up``: the world's up direction in the camera frame; ground-class points (driveable surface,
    other flat, sidewalk, terrain) are then horizontal discs (per-pixel plane depth), others
    fronto-parallel discs; a ground disc covers ``ground_radius`` metres around its point.
    """
    h, w = int(hw[0]), int(hw[1])
    k = np.asarray(cam2img, np.float64)
    ok = points_cam[:, 2] > 0.3
    p, lab = np.ascontiguousarray(points_cam[ok]), labels[ok]
    z = p[:, 2]
    uv = p @ k.T
    u, v = uv[:, 0] / z, uv[:, 1] / z
    margin = max_radius_px * 2 + 1
    ok = (u > -margin) & (u < w + margin) & (v > -margin) & (v < h + margin)
    u, v, p, z, lab = u[ok], v[ok], np.ascontiguousarray(p[ok]), z[ok], lab[ok]
    planar = np.isin(lab, GROUND_IDS) if up is not None else np.zeros(len(lab), bool)
    up = np.zeros(3) if up is None else np.asarray(up, np.float64)
    f = float(k[0, 0])
    r1 = np.clip(np.round(f * splat_radius / z), 0, max_radius_px).astype(np.int64)
    r2 = np.clip(np.round(2 * f * splat_radius / z), 1, 2 * max_radius_px).astype(np.int64)
    args = (planar, up, float(ground_radius) ** 2, k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    zocc = np.full((h, w), np.inf)
    _splat(u, v, p, lab, r2, *args, zocc, np.zeros((h, w), np.uint8))
    zbuf = np.full((h, w), np.inf)
    lbuf = np.full((h, w), IGNORE, np.uint8)
    _splat(u, v, p, lab, r1, *args, zbuf, lbuf)
    hidden = zbuf > zocc * HIDDEN_REL + HIDDEN_ABS
    depth = np.where(np.isfinite(zbuf) & ~hidden, zbuf, 0.0)
    sem = np.where(depth > 0, lbuf, IGNORE).astype(np.uint8)
    for _ in range(hole_passes):
        depth, sem = _fill_holes(depth, sem, 5)
    return depth.astype(np.float32), sem
