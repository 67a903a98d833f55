"""Ray casting of the analytic scene (numba): depth, class, normal and a shaded colour per ray.

Acceleration: the primitives are binned into a uniform 2D grid over the global xy plane; each ray
walks that grid with a 2D DDA (Amanatides & Woo) from the camera until its nearest hit lies before
the current cell's exit, the ground hit, ``t_max`` or the top of the tallest solid.

Rays are ``o + t d`` with any scale of ``d``: with camera rays ``d = R K^-1 [u, v, 1]`` the hit
parameter ``t`` *is* the z-depth, with unit ``d`` it is the range.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from shelfocc.synthetic.primitives import BR, CLS, CX, CY, CZ, HZ, NCOL, intersect
from shelfocc.synthetic.road import ground_hit

SKY = 255
#: ``prim_id`` of ground hits and of rays that hit nothing.
GROUND_ID, SKY_ID = -1, -2


def build_bins(prims: np.ndarray, cell: float = 4.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin primitives into a 2D grid.

    Args:
        prims: ``(P, NCOL) float64`` primitive rows (global frame).
        cell: cell edge in metres.

    Returns:
        ``(meta, start, items)``: ``meta (6,) float64`` = ``x0, y0, cell, nx, ny, z_top`` (z_top:
        top of the tallest solid), ``start (nx * ny + 1,) int64`` CSR offsets and ``items (K,) int32``
        primitive indices, cell ``(i, j)`` at ``i * ny + j``.
    """
    prims = np.asarray(prims, dtype=np.float64).reshape(-1, NCOL)
    if len(prims) == 0:
        return np.array([0.0, 0.0, cell, 1, 1, 0.0]), np.zeros(2, dtype=np.int64), np.zeros(0, np.int32)
    lo = prims[:, [CX, CY]] - prims[:, [BR]]
    hi = prims[:, [CX, CY]] + prims[:, [BR]]
    x0, y0 = np.floor(lo.min(0) / cell) * cell - cell
    nx = int(np.ceil((hi[:, 0].max() - x0) / cell)) + 1
    ny = int(np.ceil((hi[:, 1].max() - y0) / cell)) + 1
    i0 = np.floor((lo[:, 0] - x0) / cell).astype(np.int64)
    i1 = np.floor((hi[:, 0] - x0) / cell).astype(np.int64)
    j0 = np.floor((lo[:, 1] - y0) / cell).astype(np.int64)
    j1 = np.floor((hi[:, 1] - y0) / cell).astype(np.int64)
    ni, nj = i1 - i0 + 1, j1 - j0 + 1
    counts = ni * nj
    ids = np.repeat(np.arange(len(prims), dtype=np.int32), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    nj_r = np.repeat(nj, counts)
    cells = (np.repeat(i0, counts) + local // nj_r) * ny + np.repeat(j0, counts) + local % nj_r
    order = np.argsort(cells, kind='stable')
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.add.at(start, cells + 1, 1)
    start = np.cumsum(start)
    z_top = float((prims[:, CZ] + prims[:, HZ]).max())
    meta = np.array([x0, y0, cell, nx, ny, z_top], dtype=np.float64)
    return meta, start, ids[order].astype(np.int32)


@numba.njit(cache=True)
def _trace(ox, oy, oz, dx, dy, dz, t_max, prims, meta, start, items, road, bands):
    """Nearest hit of one ray: ``(t, class, prim id, nx, ny, nz)`` (t = inf, SKY, SKY_ID if none)."""
    best_t, best_c, best_p = np.inf, SKY, SKY_ID
    bnx, bny, bnz = 0.0, 0.0, 1.0
    tg, cg, gnx, gny, gnz = ground_hit(road, bands, ox, oy, oz, dx, dy, dz, t_max)
    if tg < np.inf:
        best_t, best_c, best_p = tg, cg, GROUND_ID
        bnx, bny, bnz = gnx, gny, gnz
    t_end = min(best_t, t_max)
    z_top = meta[5]
    t_lo = 0.0
    if oz > z_top:  # above every solid: only the part of a descending ray below z_top matters
        if dz >= 0.0:
            return best_t, best_c, best_p, bnx, bny, bnz
        t_lo = (z_top - oz) / dz
    elif dz > 0.0:
        t_end = min(t_end, (z_top - oz) / dz)
    x0, y0, cell = meta[0], meta[1], meta[2]
    nx, ny = int(meta[3]), int(meta[4])
    # clip the ray to the grid box in xy
    t_hi = t_end
    for a in range(2):
        o = ox if a == 0 else oy
        d = dx if a == 0 else dy
        lo = x0 if a == 0 else y0
        hi = lo + (nx if a == 0 else ny) * cell
        if abs(d) < 1e-15:
            if o < lo or o >= hi:
                return best_t, best_c, best_p, bnx, bny, bnz
        else:
            ta, tb = (lo - o) / d, (hi - o) / d
            if ta > tb:
                ta, tb = tb, ta
            t_lo, t_hi = max(t_lo, ta), min(t_hi, tb)
    if t_lo >= t_hi:
        return best_t, best_c, best_p, bnx, bny, bnz
    px, py = ox + t_lo * dx, oy + t_lo * dy
    i = min(max(int(math.floor((px - x0) / cell)), 0), nx - 1)
    j = min(max(int(math.floor((py - y0) / cell)), 0), ny - 1)
    si = 1 if dx > 0 else -1
    sj = 1 if dy > 0 else -1
    if abs(dx) > 1e-15:
        nxt = x0 + (i + (1 if dx > 0 else 0)) * cell
        tmx, tdx = (nxt - ox) / dx, cell / abs(dx)
    else:
        tmx, tdx = np.inf, np.inf
    if abs(dy) > 1e-15:
        nxt = y0 + (j + (1 if dy > 0 else 0)) * cell
        tmy, tdy = (nxt - oy) / dy, cell / abs(dy)
    else:
        tmy, tdy = np.inf, np.inf
    dxy2 = dx * dx + dy * dy
    recent = np.full(8, -1, dtype=np.int32)  # mailbox: primitives already tested by this ray
    n_recent = 0
    while True:
        c = i * ny + j
        for k in range(start[c], start[c + 1]):
            p = items[k]
            seen = False
            for q in range(8):
                if recent[q] == p:
                    seen = True
            if seen:
                continue
            recent[n_recent % 8] = p
            n_recent += 1
            # cheap reject: the ray's xy line misses the primitive's bounding circle
            qx, qy = prims[p, CX] - ox, prims[p, CY] - oy
            cr = qx * dy - qy * dx
            if dxy2 > 0.0 and cr * cr > prims[p, BR] * prims[p, BR] * dxy2 * 1.0001:
                continue
            t, nxx, nyy, nzz = intersect(prims[p], ox, oy, oz, dx, dy, dz, 1e-6)
            if t < best_t and t <= t_max:
                best_t, best_c, best_p = t, int(prims[p, CLS]), p
                bnx, bny, bnz = nxx, nyy, nzz
        t_exit = min(tmx, tmy)
        if best_t <= t_exit or t_exit >= t_hi:
            break
        if tmx < tmy:
            i += si
            tmx += tdx
        else:
            j += sj
            tmy += tdy
        if i < 0 or j < 0 or i >= nx or j >= ny:
            break
    if best_t > t_max:
        return np.inf, SKY, SKY_ID, 0.0, 0.0, 1.0
    return best_t, best_c, best_p, bnx, bny, bnz


@numba.njit(parallel=True, cache=True)
def cast_rays(origin: np.ndarray, dirs: np.ndarray, t_max: float, prims: np.ndarray, meta: np.ndarray,
              start: np.ndarray, items: np.ndarray, road: np.ndarray,
              bands: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cast rays from one origin.

    Args:
        origin: ``(3,) float64`` global ray origin; dirs: ``(N, 3) float64`` directions.
        t_max: hits beyond this ray parameter are discarded (sky).

    Returns:
        ``t (N,) float64`` (inf = no hit), ``cls (N,) uint8`` (255 = sky), ``pid (N,) int32``
        (primitive row, -1 ground, -2 sky), ``normal (N, 3) float32`` (global, unit).
    """
    n = dirs.shape[0]
    t_out = np.empty(n, dtype=np.float64)
    c_out = np.empty(n, dtype=np.uint8)
    p_out = np.empty(n, dtype=np.int32)
    n_out = np.empty((n, 3), dtype=np.float32)
    for r in prange(n):
        t, c, p, a, b, cz = _trace(origin[0], origin[1], origin[2], dirs[r, 0], dirs[r, 1],
                                   dirs[r, 2], t_max, prims, meta, start, items, road, bands)
        t_out[r], c_out[r], p_out[r] = t, c, p
        n_out[r, 0], n_out[r, 1], n_out[r, 2] = a, b, cz
    return t_out, c_out, p_out, n_out
