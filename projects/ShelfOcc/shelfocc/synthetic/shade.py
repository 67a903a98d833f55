"""Colours of ray hits: per-class / per-primitive base colour, lane markings, facade windows,
value-noise texture, Lambert sun + ambient, distance haze and a sky gradient (numba)."""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.synthetic.primitives import (
    CZ,
    HX,
    HY,
    TEX,
    TEX_BUILDING,
    TEX_CAR,
    TEX_FOLIAGE,
    TEX_STRIPES,
    B,
    G,
    R,
    to_local,
)
from shelfocc.synthetic.render import GROUND_ID, SKY_ID
from shelfocc.synthetic.road import road_coords

_ROAD, _SIDEWALK = CLASS_TO_ID['driveable_surface'], CLASS_TO_ID['sidewalk']
_TERRAIN = CLASS_TO_ID['terrain']

#: Ground colours (RGB 0..1) by class id; unlisted classes are grey.
GROUND_COLORS = np.full((17, 3), 0.5)
GROUND_COLORS[_ROAD] = (0.30, 0.30, 0.32)
GROUND_COLORS[_SIDEWALK] = (0.62, 0.60, 0.57)
GROUND_COLORS[_TERRAIN] = (0.40, 0.50, 0.26)
GROUND_COLORS[CLASS_TO_ID['other_flat']] = (0.45, 0.40, 0.35)
SUN = np.array([0.45, 0.25, 0.86]) / np.linalg.norm([0.45, 0.25, 0.86])


@numba.njit(cache=True)
def _hash3(i, j, k):
    h = (i * 73856093) ^ (j * 19349663) ^ (k * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return (h & 0xFFFF) / 65535.0


@numba.njit(cache=True)
def _noise(x, y, z, f):
    return _hash3(int(math.floor(x * f)), int(math.floor(y * f)), int(math.floor(z * f)))


@numba.njit(parallel=True, cache=True)
def shade(origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, pid: np.ndarray, normal: np.ndarray, cls: np.ndarray,
          prims: np.ndarray, road: np.ndarray, ground_colors: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """``(N, 3) float32`` RGB in 0..1 for the hits returned by :func:`.render.cast_rays`."""
    n = dirs.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    for r in prange(n):
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        if pid[r] == SKY_ID:
            el = max(dz / dn, 0.0)
            out[r, 0] = 0.70 - 0.35 * el
            out[r, 1] = 0.80 - 0.25 * el
            out[r, 2] = 0.95 - 0.05 * el
            continue
        x, y, z = origin[0] + t[r] * dx, origin[1] + t[r] * dy, origin[2] + t[r] * dz
        nx, ny, nz = normal[r, 0], normal[r, 1], normal[r, 2]
        tex_amp = 0.25
        if pid[r] == GROUND_ID:
            c = int(cls[r])
            cr, cg, cb = ground_colors[c, 0], ground_colors[c, 1], ground_colors[c, 2]
            if c == _ROAD:
                s, d = road_coords(road, x, y)
                mark = (abs(d) < 0.08 and (s % 9.0) < 4.5) or abs(abs(d) - 3.5) < 0.07
                if mark:
                    cr, cg, cb = 0.88, 0.88, 0.82
                tex_amp = 0.12
            elif c == _SIDEWALK:
                s, d = road_coords(road, x, y)
                if (s % 2.0) < 0.04 or abs(z) < 0.149:
                    cr, cg, cb = cr * 0.8, cg * 0.8, cb * 0.8  # slab joints and the curb face
            elif c == _TERRAIN:
                tex_amp = 0.45
        else:
            p = prims[pid[r]]
            cr, cg, cb = p[R], p[G], p[B]
            tex = int(p[TEX])
            lx, ly, _ = to_local(p, x, y, z)
            if tex == TEX_BUILDING and abs(nz) < 0.5:
                u = ly if abs(lx) > abs(ly) * p[HX] / max(p[HY], 1e-6) else lx
                if 1.0 < (u % 3.2) < 2.6 and 1.1 < (z % 3.0) < 2.5:
                    cr, cg, cb = 0.18, 0.22, 0.28
            elif tex == TEX_FOLIAGE:
                tex_amp = 0.6
            elif tex == TEX_CAR and z > p[CZ] and abs(nz) < 0.6:
                cr, cg, cb = 0.12, 0.14, 0.18  # cabin glass
            elif tex == TEX_STRIPES and (z % 0.5) < 0.22:
                cr, cg, cb = 0.85, 0.15, 0.1
        nse = 0.6 * _noise(x, y, z, 3.0) + 0.4 * _noise(x, y, z, 11.0) - 0.5
        lam = 0.45 + 0.55 * max(nx * sun[0] + ny * sun[1] + nz * sun[2], 0.0)
        f = lam * (1.0 + tex_amp * nse)
        haze = 1.0 - math.exp(-t[r] * dn / 350.0)
        out[r, 0] = min(max(cr * f * (1 - haze) + 0.72 * haze, 0.0), 1.0)
        out[r, 1] = min(max(cg * f * (1 - haze) + 0.80 * haze, 0.0), 1.0)
        out[r, 2] = min(max(cb * f * (1 - haze) + 0.92 * haze, 0.0), 1.0)
    return out
