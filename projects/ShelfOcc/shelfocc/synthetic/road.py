"""The road: a centreline (straight, circular turn, straight) and its ground cross-section.

All coordinates are in the synthetic **global** frame: flat world, ground at ``z = 0``, z up.
Road coordinates ``(s, d)``: ``s`` arc length along the centreline, ``d`` signed lateral offset
(left of the driving direction > 0). The ground is a height field that is piecewise constant in
``|d|``: each band of the profile has a class and a top height (sidewalks are raised 0.15 m).

Packed arrays (numba-friendly):

* ``road`` ``(13,) float64``: ``x0, y0, th0, L1, R, sigma, phi, cx, cy, ex, ey, th1, arc_len`` -
  start point and heading, length of the first straight, turn radius, turn sign (+1 left), absolute
  turn angle, turn centre, end of the turn, heading after the turn, turn arc length.
* ``bands`` ``(B, 5) float64``: ``side (0 both, +1 left, -1 right), d_min, d_max, class id, top``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from shelfocc.core.classes import CLASS_TO_ID

TERRAIN = CLASS_TO_ID['terrain']
_SIDES = {'both': 0.0, 'left': 1.0, 'right': -1.0}


def make_road(straight_len: float, turn_radius: float, turn_deg: float,
              x0: float = 0.0, y0: float = 0.0, th0: float = 0.0) -> np.ndarray:
    """Pack a straight-turn-straight centreline into the ``(13,) float64`` road array."""
    if straight_len < 0 or turn_radius <= 0:
        raise ValueError(f'bad road: straight_len={straight_len}, turn_radius={turn_radius}')
    phi = math.radians(abs(turn_deg))
    if phi >= 2 * math.pi:
        raise ValueError(f'turn_deg must be below 360, got {turn_deg}')
    sg = 1.0 if turn_deg >= 0 else -1.0
    ax, ay = x0 + straight_len * math.cos(th0), y0 + straight_len * math.sin(th0)
    cx, cy = ax - sg * turn_radius * math.sin(th0), ay + sg * turn_radius * math.cos(th0)
    th1 = th0 + sg * phi
    ex, ey = cx + sg * turn_radius * math.sin(th1), cy - sg * turn_radius * math.cos(th1)
    return np.array([x0, y0, th0, straight_len, turn_radius, sg, phi, cx, cy, ex, ey, th1,
                     phi * turn_radius], dtype=np.float64)


def make_bands(profile: Sequence[Sequence]) -> np.ndarray:
    """Pack a ground profile (see ``config.DEFAULT_PROFILE``) into ``(B, 5) float64``."""
    rows = []
    for i, band in enumerate(profile):
        if len(band) != 5:
            raise ValueError(f'ground_profile[{i}]: expected (side, d_min, d_max, class, top), got {band!r}')
        side, lo, hi, cls, top = band
        if side not in _SIDES:
            raise ValueError(f'ground_profile[{i}]: side must be one of {list(_SIDES)}, got {side!r}')
        if cls not in CLASS_TO_ID or CLASS_TO_ID[cls] > 16:
            raise ValueError(f'ground_profile[{i}]: unknown class {cls!r}')
        if not 0 <= lo < hi:
            raise ValueError(f'ground_profile[{i}]: need 0 <= d_min < d_max, got {lo}, {hi}')
        rows.append([_SIDES[side], lo, hi, CLASS_TO_ID[cls], top])
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


@numba.njit(cache=True)
def road_coords(road: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """``(s, d)`` road coordinates of the global point ``(x, y)`` (nearest centreline piece)."""
    x0, y0, th0, l1, rad, sg = road[0], road[1], road[2], road[3], road[4], road[5]
    phi, cx, cy, ex, ey, th1, alen = road[6], road[7], road[8], road[9], road[10], road[11], road[12]
    c0, s0 = math.cos(th0), math.sin(th0)
    px, py = x - x0, y - y0
    sa = px * c0 + py * s0
    da = -px * s0 + py * c0
    best_s, best_d = sa, da
    best = abs(da) if sa <= l1 else np.inf
    c1, s1 = math.cos(th1), math.sin(th1)
    qx, qy = x - ex, y - ey
    sc = qx * c1 + qy * s1
    dc = -qx * s1 + qy * c1
    if sc >= 0.0 and abs(dc) < best:
        best_s, best_d, best = l1 + alen + sc, dc, abs(dc)
    if alen > 0.0:
        wx, wy = sg * (x - cx), sg * (y - cy)
        th = math.atan2(wx, -wy)
        dth = sg * (th - th0)
        # wrap into [phi/2 - pi, phi/2 + pi)
        dth = (dth - 0.5 * phi + math.pi) % (2.0 * math.pi) - math.pi + 0.5 * phi
        if 0.0 <= dth <= phi:
            r = math.sqrt((x - cx) ** 2 + (y - cy) ** 2)
            darc = sg * (rad - r)
            if abs(darc) < best:
                best_s, best_d, best = l1 + dth * rad, darc, abs(darc)
    return best_s, best_d


@numba.njit(cache=True)
def road_pose(road: np.ndarray, s: float, d: float) -> tuple[float, float, float]:
    """Global ``(x, y, heading)`` of road coordinates ``(s, d)``; heading = centreline direction."""
    x0, y0, th0, l1, rad, sg = road[0], road[1], road[2], road[3], road[4], road[5]
    cx, cy, ex, ey, th1, alen = road[7], road[8], road[9], road[10], road[11], road[12]
    if s <= l1:
        c, sn = math.cos(th0), math.sin(th0)
        return x0 + s * c - d * sn, y0 + s * sn + d * c, th0
    if s <= l1 + alen:
        th = th0 + sg * (s - l1) / rad
        c, sn = math.cos(th), math.sin(th)
        px, py = cx + sg * rad * sn, cy - sg * rad * c
        return px - d * sn, py + d * c, th
    u = s - l1 - alen
    c, sn = math.cos(th1), math.sin(th1)
    return ex + u * c - d * sn, ey + u * sn + d * c, th1


@numba.njit(cache=True)
def band_at(bands: np.ndarray, d: float) -> tuple[int, float]:
    """``(class id, top height)`` of the ground at lateral offset ``d`` (terrain, 0 beyond)."""
    ad = abs(d)
    for b in range(bands.shape[0]):
        side = bands[b, 0]
        if (side == 0.0 or side * d > 0.0) and bands[b, 1] <= ad < bands[b, 2]:
            return int(bands[b, 3]), bands[b, 4]
    return TERRAIN, 0.0


@numba.njit(cache=True)
def ground_at(road: np.ndarray, bands: np.ndarray, x: float, y: float) -> tuple[int, float, float, float]:
    """``(class id, top height, s, d)`` of the ground at global ``(x, y)``."""
    s, d = road_coords(road, x, y)
    cls, top = band_at(bands, d)
    return cls, top, s, d


@numba.njit(cache=True)
def ground_hit(road: np.ndarray, bands: np.ndarray, ox: float, oy: float, oz: float, dx: float, dy: float,
               dz: float, t_max: float) -> tuple[float, int, float, float, float]:
    """First hit of the ray ``o + t d`` (any scale of ``d``) with the ground height field.

    Returns ``(t, class id, nx, ny, nz)``; ``t = inf`` when there is no hit before ``t_max``.
    Raised bands are found on the plane of the highest top; curbs (vertical faces) by marching the
    ray between the highest top and ``z = 0`` in 0.1 m steps and bisecting.
    """
    if dz >= 0.0:
        return np.inf, -1, 0.0, 0.0, 1.0
    hmax = 0.0
    for b in range(bands.shape[0]):
        hmax = max(hmax, bands[b, 4])
    if oz <= hmax:
        return np.inf, -1, 0.0, 0.0, 1.0
    t_top = (hmax - oz) / dz
    if t_top > t_max:
        return np.inf, -1, 0.0, 0.0, 1.0
    cls, top, s, d = ground_at(road, bands, ox + t_top * dx, oy + t_top * dy)
    if top >= hmax or hmax == 0.0:
        return t_top, cls, 0.0, 0.0, 1.0
    t_bot = -oz / dz
    # the segment between the two planes can only hit a curb if its lateral offsets reach a
    # raised band (d is continuous along the segment and nearly linear over its length)
    cb, topb, sb, db = ground_at(road, bands, ox + t_bot * dx, oy + t_bot * dy)
    d_lo, d_hi = min(d, db), max(d, db)
    reach = False
    for b in range(bands.shape[0]):
        if bands[b, 4] > 0.0:
            side = bands[b, 0]
            if side >= 0.0 and d_hi >= bands[b, 1] and d_lo < bands[b, 2]:
                reach = True
            if side <= 0.0 and -d_lo >= bands[b, 1] and -d_hi < bands[b, 2]:
                reach = True
    if not reach:
        if t_bot > t_max:
            return np.inf, -1, 0.0, 0.0, 1.0
        return t_bot, cb, 0.0, 0.0, 1.0
    horiz = (t_bot - t_top) * math.sqrt(dx * dx + dy * dy)
    n = min(int(horiz / 0.1) + 1, 64)
    t_prev = t_top
    for i in range(1, n + 1):
        t = t_top + (t_bot - t_top) * i / n
        z = oz + t * dz
        cls, top, s, d = ground_at(road, bands, ox + t * dx, oy + t * dy)
        if top >= z - 1e-9 and top > 0.0:
            lo, hi = t_prev, t
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                c2, top2, s2, d2 = ground_at(road, bands, ox + mid * dx, oy + mid * dy)
                if top2 >= oz + mid * dz:
                    hi = mid
                else:
                    lo = mid
            cls, top, s, d = ground_at(road, bands, ox + hi * dx, oy + hi * dy)
            if hi > t_max:
                return np.inf, -1, 0.0, 0.0, 1.0
            hn = math.sqrt(dx * dx + dy * dy)
            if top >= oz + hi * dz - 1e-3 and top - (oz + hi * dz) < 1e-3:
                return hi, cls, 0.0, 0.0, 1.0  # landed on the top face
            return hi, cls, -dx / hn, -dy / hn, 0.0
        t_prev = t
    if t_bot > t_max:
        return np.inf, -1, 0.0, 0.0, 1.0
    cls, top, s, d = ground_at(road, bands, ox + t_bot * dx, oy + t_bot * dy)
    return t_bot, cls, 0.0, 0.0, 1.0
