"""Analytic solids of the synthetic scene and their numba ray / point tests.

A scene is a ``(P, NCOL) float64`` array, one row per solid, in the global frame (z up):

=====  ==========================================================================================
col    meaning
=====  ==========================================================================================
TYPE   ``BOX`` (yawed box), ``CYL`` (vertical cylinder), ``ELL`` (yawed ellipsoid)
CLS    Occ3D class id 0..16
CX-CZ  centre (m)
HX-HZ  half sizes (box), ``r, r, half height`` (cylinder), radii (ellipsoid), in the local frame
COS,   cos/sin of the yaw (rotation about z; local x = ``(COS, SIN)`` in global)
SIN
R-B    base colour, 0..1
TEX    texture kind (``TEX_*``)
BR     bounding radius in xy (for binning and culling)
=====  ==========================================================================================

The same rows drive rendering (:mod:`.render`) and voxel labels (:mod:`.voxelize`), so GT and
images see one geometry.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

TYPE, CLS, CX, CY, CZ, HX, HY, HZ, COS, SIN, R, G, B, TEX, BR = range(15)
NCOL = 15
BOX, CYL, ELL = 0, 1, 2
TEX_PLAIN, TEX_BUILDING, TEX_FOLIAGE, TEX_BARK, TEX_CAR, TEX_STRIPES = range(6)


def make_prim(kind: int, cls: int, center: ArrayLike, half: ArrayLike, yaw: float = 0.0,
              color: ArrayLike = (0.5, 0.5, 0.5),
              tex: int = TEX_PLAIN) -> np.ndarray:
    """One ``(NCOL,) float64`` primitive row."""
    row = np.zeros(NCOL, dtype=np.float64)
    row[TYPE], row[CLS] = kind, cls
    row[CX:CZ + 1] = center
    row[HX:HZ + 1] = half
    if min(half) <= 0:
        raise ValueError(f'primitive half sizes must be positive, got {half}')
    row[COS], row[SIN] = math.cos(yaw), math.sin(yaw)
    row[R:B + 1] = color
    row[TEX] = tex
    row[BR] = math.hypot(half[0], half[1]) if kind != CYL else half[0]
    return row


@numba.njit(cache=True)
def to_local(p: np.ndarray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Global point -> the primitive's local frame (centre at 0, axes along its yaw)."""
    px, py, pz = x - p[CX], y - p[CY], z - p[CZ]
    c, s = p[COS], p[SIN]
    return c * px + s * py, -s * px + c * py, pz


@numba.njit(cache=True)
def contains(p: np.ndarray, x: float, y: float, z: float) -> bool:
    """True when the global point ``(x, y, z)`` is inside primitive row ``p`` (closed set)."""
    lx, ly, lz = to_local(p, x, y, z)
    kind = int(p[TYPE])
    if kind == BOX:
        return abs(lx) <= p[HX] and abs(ly) <= p[HY] and abs(lz) <= p[HZ]
    if kind == CYL:
        return lx * lx + ly * ly <= p[HX] * p[HX] and abs(lz) <= p[HZ]
    qx, qy, qz = lx / p[HX], ly / p[HY], lz / p[HZ]
    return qx * qx + qy * qy + qz * qz <= 1.0


@numba.njit(cache=True)
def intersect(p: np.ndarray, ox: float, oy: float, oz: float, dx: float, dy: float, dz: float,
              t_min: float) -> tuple[float, float, float, float]:
    """Entry of the ray ``o + t d`` (any scale of ``d``) into primitive ``p``.

    Returns ``(t, nx, ny, nz)`` with the global outward unit normal at the entry point, or
    ``t = inf`` when the ray misses or enters before ``t_min`` (rays starting inside see nothing).
    """
    lx, ly, lz = to_local(p, ox, oy, oz)
    c, s = p[COS], p[SIN]
    ex, ey, ez = c * dx + s * dy, -s * dx + c * dy, dz
    kind = int(p[TYPE])
    t0, t1 = -np.inf, np.inf
    nlx, nly, nlz = 0.0, 0.0, 0.0
    if kind == BOX:
        o3 = (lx, ly, lz)
        e3 = (ex, ey, ez)
        h3 = (p[HX], p[HY], p[HZ])
        axis, sign = -1, 0.0
        for a in range(3):
            if abs(e3[a]) < 1e-12:
                if abs(o3[a]) > h3[a]:
                    return np.inf, 0.0, 0.0, 0.0
                continue
            ta = (-h3[a] - o3[a]) / e3[a]
            tb = (h3[a] - o3[a]) / e3[a]
            if ta > tb:
                ta, tb = tb, ta
            if ta > t0:
                t0, axis = ta, a
                sign = -1.0 if e3[a] > 0 else 1.0
            t1 = min(t1, tb)
        if t0 > t1 or axis < 0:
            return np.inf, 0.0, 0.0, 0.0
        if axis == 0:
            nlx = sign
        elif axis == 1:
            nly = sign
        else:
            nlz = sign
    elif kind == CYL:
        r = p[HX]
        a = ex * ex + ey * ey
        side = True
        if a < 1e-18:
            if lx * lx + ly * ly > r * r:
                return np.inf, 0.0, 0.0, 0.0
        else:
            b = lx * ex + ly * ey
            cc = lx * lx + ly * ly - r * r
            disc = b * b - a * cc
            if disc < 0.0:
                return np.inf, 0.0, 0.0, 0.0
            sq = math.sqrt(disc)
            t0, t1 = (-b - sq) / a, (-b + sq) / a
        if abs(ez) < 1e-12:
            if abs(lz) > p[HZ]:
                return np.inf, 0.0, 0.0, 0.0
        else:
            ta, tb = (-p[HZ] - lz) / ez, (p[HZ] - lz) / ez
            if ta > tb:
                ta, tb = tb, ta
            if ta > t0:
                t0, side = ta, False
            t1 = min(t1, tb)
        if t0 > t1:
            return np.inf, 0.0, 0.0, 0.0
        if side:
            nlx, nly = (lx + t0 * ex) / r, (ly + t0 * ey) / r
        else:
            nlz = -1.0 if ez > 0 else 1.0
    else:
        hx, hy, hz = p[HX], p[HY], p[HZ]
        qx, qy, qz = lx / hx, ly / hy, lz / hz
        fx, fy, fz = ex / hx, ey / hy, ez / hz
        a = fx * fx + fy * fy + fz * fz
        b = qx * fx + qy * fy + qz * fz
        cc = qx * qx + qy * qy + qz * qz - 1.0
        disc = b * b - a * cc
        if disc < 0.0 or a < 1e-18:
            return np.inf, 0.0, 0.0, 0.0
        sq = math.sqrt(disc)
        t0, t1 = (-b - sq) / a, (-b + sq) / a
        nlx = (lx + t0 * ex) / (hx * hx)
        nly = (ly + t0 * ey) / (hy * hy)
        nlz = (lz + t0 * ez) / (hz * hz)
        nn = math.sqrt(nlx * nlx + nly * nly + nlz * nlz)
        nlx, nly, nlz = nlx / nn, nly / nn, nlz / nn
    if t0 < t_min:
        return np.inf, 0.0, 0.0, 0.0
    return t0, c * nlx - s * nly, s * nlx + c * nly, nlz
