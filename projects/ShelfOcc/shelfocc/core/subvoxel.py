"""Sub-voxel evidence of the ray-count filter: where inside its voxel each voxel holds points.

The filter's sub-voxel test (``count_ray_traversals(sub_mask=...)``, ``conf_filter.subvoxel_div``) counts
a pass through a voxel only for rays that cross one of the sub-cells its points fill, so that a ray
skimming a voxel its surface only partly fills is no evidence against it. Pure numpy/numba; frames follow
:mod:`shelfocc.core.geometry` (points in the grid's frame).
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numba.cpython.unsafe.numbers import trailing_zeros

from shelfocc.core.grid import VoxelGrid

_INF = np.inf


@nb.njit(cache=True)
def _subvoxel_masks(points, lower, vs, nx, ny, nz, div, dilate, out):
    inv = div / vs
    for i in range(points.shape[0]):
        px = np.float64(points[i, 0]) - lower[0]
        py = np.float64(points[i, 1]) - lower[1]
        pz = np.float64(points[i, 2]) - lower[2]
        fx = px / vs
        fy = py / vs
        fz = pz / vs
        if not (fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < nx and fy < ny and fz < nz):
            continue
        ix, iy, iz = int(fx), int(fy), int(fz)
        cx = max(min(int((px - ix * vs) * inv), div - 1), 0)
        cy = max(min(int((py - iy * vs) * inv), div - 1), 0)
        cz = max(min(int((pz - iz * vs) * inv), div - 1), 0)
        f = (ix * ny + iy) * nz + iz
        m = out[f]
        for ax in range(max(cx - dilate, 0), min(cx + dilate, div - 1) + 1):
            for ay in range(max(cy - dilate, 0), min(cy + dilate, div - 1) + 1):
                for az in range(max(cz - dilate, 0), min(cz + dilate, div - 1) + 1):
                    m |= np.uint64(1) << np.uint64((ax * div + ay) * div + az)
        out[f] = m


def subvoxel_masks(points: np.ndarray, grid: VoxelGrid, div: int = 4, dilate: int = 1,
                   out: np.ndarray | None = None) -> np.ndarray:
    """Where inside its voxel each voxel holds points: a bit mask of ``div^3`` sub-cells per voxel.

    Bit ``(cx * div + cy) * div + cz`` of voxel ``f`` is set when a point lies in that sub-cell, or
    within ``dilate`` sub-cells of it (Chebyshev, inside the voxel). The ray-count filter's sub-voxel
    test (``count_ray_traversals(sub_mask=...)``) counts a pass only for rays that cross a set sub-cell.

    Args:
        points: ``(N, 3)`` points in ``grid``'s frame (outside ones are ignored).
        grid: the voxel grid.
        div: sub-cells per voxel edge, 2 to 4 (``div^3 <= 64`` bits).
        dilate: sub-cells of dilation (0 = only the cells the points lie in).
        out: ``(grid.num_voxels,) uint64`` masks to add these points' bits to (OR), e.g. to build the
            masks of many point sets without concatenating them; a new zero array if None.

    Returns:
        ``(grid.num_voxels,) uint64`` (``out`` where given); 0 for voxels without points.
    """
    div, dilate = int(div), int(dilate)
    if not 2 <= div <= 4:
        raise ValueError(f'div must be 2, 3 or 4 (div^3 bits of a uint64), got {div}')
    if dilate < 0:
        raise ValueError(f'dilate must be >= 0, got {dilate}')
    points = np.ascontiguousarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must be (N, 3), got {points.shape}')
    if out is None:
        out = np.zeros(grid.num_voxels, dtype=np.uint64)
    elif out.shape != (grid.num_voxels,) or out.dtype != np.uint64 or not out.flags.c_contiguous:
        raise ValueError(f'out must be a contiguous ({grid.num_voxels},) uint64 array, got {out.shape} {out.dtype}')
    nx, ny, nz = grid.shape
    _subvoxel_masks(points, np.asarray(grid.lower, np.float64), float(grid.voxel_size), nx, ny, nz, div,
                    dilate, out)
    return out


@nb.njit(cache=True)
def _drop_sparse(masks, flat, labels, class_floor):
    """Per voxel the points' count and the smallest floor of their classes; the mask cleared where the count is
    below it. An index past the masks returns its value (the caller raises)."""
    n = masks.shape[0]
    count = np.zeros(n, np.int64)
    need = np.full(n, np.iinfo(np.int64).max)
    for i in range(flat.shape[0]):
        f = flat[i]
        if f < 0:
            continue
        if f >= n:
            return f
        count[f] += 1
        need[f] = min(need[f], class_floor[labels[i]])
    for v in range(n):
        if count[v] < need[v]:
            masks[v] = 0
    return -1


def drop_sparse_masks(masks: np.ndarray, flat: np.ndarray, min_points: int | np.ndarray,
                      labels: np.ndarray | None = None) -> np.ndarray:
    """Clear (in place) the masks of the voxels that hold fewer than ``min_points`` of the points.

    The confidence filter prunes such voxels whatever their passes (``fusion.confirmed_points`` keeps a
    voxel's points only where it holds at least ``min_points`` kept points), so their sub-voxel test in
    ``count_ray_traversals`` is wasted work: on a noisy sequence they are half of the masked voxels, and
    the test takes ~40 % less time without them. The filter's result is the same.

    Args:
        masks: ``(X * Y * Z,) uint64`` sub-voxel masks (:func:`subvoxel_masks`), cleared in place.
        flat: ``(N,)`` integer flat voxel index of each of the points the filter keeps or drops, -1 outside.
        min_points: the filter's pruning threshold (``<= 1``: nothing to clear); or ``(K,)`` integers, the
            threshold of each class (``fusion.confirmed_points``' per-class floor), with ``labels``: a voxel's
            mask is cleared where it holds fewer points than the smallest threshold of its points' classes.
        labels: ``(N,)`` class ids of the points (needed with per-class thresholds).

    Returns:
        ``masks``.
    """
    floor = np.atleast_1d(np.asarray(min_points, dtype=np.int64))
    if floor.max(initial=0) <= 1 or not len(masks):
        return masks
    flat = np.asarray(flat)
    if len(floor) > 1 and (labels is None or len(labels) != len(flat)):
        raise ValueError(f'per-class thresholds need the labels of the {len(flat)} points')
    labels = np.zeros(len(flat), np.uint8) if len(floor) == 1 else np.ascontiguousarray(labels, np.uint8)
    if len(labels) and int(labels.max()) >= len(floor):
        raise ValueError(f'labels: class {int(labels.max())} has no threshold (min_points has {len(floor)})')
    flat = np.ascontiguousarray(flat, dtype=flat.dtype if flat.dtype in (np.int32, np.int64) else np.int64)
    bad = _drop_sparse(masks, flat, labels, floor)
    if bad >= 0:
        raise ValueError(f'flat indexes voxel {bad}; the masks have {len(masks)} voxels')
    return masks


def box_masks(div: int) -> np.ndarray:
    """``(3, div, div) uint64``: ``[axis, lo, hi]`` the bits ``(cx * div + cy) * div + cz`` of the
    sub-cells whose index along ``axis`` lies in ``[lo, hi]`` (the boxes of :func:`chord_crosses_marks`)."""
    out = np.zeros((3, div, div), np.uint64)
    for bit, c in enumerate(np.ndindex(div, div, div)):
        for axis in range(3):
            for lo in range(c[axis] + 1):
                for hi in range(c[axis], div):
                    out[axis, lo, hi] |= np.uint64(1) << np.uint64(bit)
    return out


@nb.njit(inline='always')
def _sub_axis(o, d, b, h, t0, div):
    """Mini-walk set-up along one axis inside a voxel of lower face ``b`` and sub-cell size ``h``: the
    sub-cell index at ``t0``, its step, the parameter of its next boundary and the spacing."""
    c = min(max(int(np.floor((o + t0 * d - b) / h)), 0), div - 1)
    if d > 0.0:
        return c, 1, (b + (c + 1) * h - o) / d, h / d
    if d < 0.0:
        return c, -1, (b + c * h - o) / d, -h / d
    return c, 0, _INF, _INF


@nb.njit(inline='always')
def _walk_marks(m, bx, by, bz, ox, oy, oz, dx, dy, dz, t0, t1, vs, div):
    """Exact test of :func:`chord_crosses_marks`: a DDA walk over the voxel's sub-cells (at most
    ``3 div - 2`` of them) from the one at ``t0``, up to the boundary at or beyond ``t1``."""
    h = vs / div
    cx, sx, tx, dtx = _sub_axis(ox, dx, bx, h, t0, div)
    cy, sy, ty, dty = _sub_axis(oy, dy, by, h, t0, div)
    cz, sz, tz, dtz = _sub_axis(oz, dz, bz, h, t0, div)
    for _ in range(3 * div):
        if (m >> np.uint64((cx * div + cy) * div + cz)) & np.uint64(1):
            return True
        if tx <= ty and tx <= tz:
            if tx >= t1:
                return False
            cx += sx
            tx += dtx
            if cx < 0 or cx >= div:
                return False
        elif ty <= tz:
            if ty >= t1:
                return False
            cy += sy
            ty += dty
            if cy < 0 or cy >= div:
                return False
        else:
            if tz >= t1:
                return False
            cz += sz
            tz += dtz
            if cz < 0 or cz >= div:
                return False
    return False


@nb.njit(inline='always')
def _slab_bounds(o, d, lo, h):
    """The ray parameters ``(l, u)`` of the slab ``lo <= o + t d <= lo + h`` of one axis: an interval ``[a, z]``
    clipped to it is ``[max(a, l), min(z, u)]`` (``(1, 0)`` where the ray runs outside the slab, parallel to it:
    empty whatever the other axes give)."""
    if d == 0.0:
        if not lo <= o < lo + h:
            return 1.0, 0.0  # empty: the clipped interval ends before it begins
        return -_INF, _INF
    u = (lo - o) / d
    w = (lo + h - o) / d
    return min(u, w), max(u, w)


@nb.njit(inline='always')
def _cells_crossed(c, bx, by, bz, ox, oy, oz, dx, dy, dz, t0, t1, vs, div):
    """Whether the chord ``[t0, t1]`` crosses one of the sub-cells of the bits ``c`` over a positive
    length: a slab test per set bit (the candidates of :func:`chord_crosses_marks`, a few). The bits go
    in order of ``(cx, cy, cz)``, so the x and y slabs of a bit are mostly the previous bit's: they are
    computed again only where ``cx`` or ``cy`` changes."""
    h = vs / div
    pcx = pcy = np.int64(-1)
    lx = ux = ly = uy = 0.0
    while c:
        bit = np.int64(trailing_zeros(c))
        c &= c - np.uint64(1)
        cx = bit // (div * div)
        cy = (bit // div) % div
        cz = bit % div
        if cx != pcx:
            lx, ux = _slab_bounds(ox, dx, bx + cx * h, h)
            pcx = cx
        if cy != pcy:
            ly, uy = _slab_bounds(oy, dy, by + cy * h, h)
            pcy = cy
        lz, uz = _slab_bounds(oz, dz, bz + cz * h, h)
        if max(max(t0, lx), max(ly, lz)) < min(min(t1, ux), min(uy, uz)):
            return True
    return False


@nb.njit(inline='always')
def chord_crosses_marks(m: np.uint64, bx: float, by: float, bz: float, ox: float, oy: float, oz: float, dx: float,
                        dy: float, dz: float, t0: float, t1: float, vs: float, div: int, box: np.ndarray) -> bool:
    """Whether the chord ``o + t d``, ``t0 <= t <= t1``, of a voxel of lower corner ``b`` crosses a set
    sub-cell of the voxel's mask ``m`` (``div^3`` bits, :func:`subvoxel_masks`).

    Cheap exact cases first, from the sub-cells of the chord's two ends and the box they span
    (``box[axis, lo, hi]``, :func:`box_masks`): a marked end cell (the walk visits both ends' cells);
    no mark in the box (the chord stays inside it); a box one cell wide along all but at most one axis
    (the chord crosses every cell of such a box). Only a chord that changes cells along two or three
    axes, with marks in its box but not at its ends, takes the sub-cell walk (:func:`_walk_marks`)."""
    inv_h = div / vs
    # the box, one axis at a time (z first: it rejects most, e.g. rays over the marks of the ground)
    az0 = min(max(int((oz + t0 * dz - bz) * inv_h), 0), div - 1)
    az1 = min(max(int((oz + t1 * dz - bz) * inv_h), 0), div - 1)
    c = m & box[2, min(az0, az1), max(az0, az1)]
    if c == 0:
        return False
    ay0 = min(max(int((oy + t0 * dy - by) * inv_h), 0), div - 1)
    ay1 = min(max(int((oy + t1 * dy - by) * inv_h), 0), div - 1)
    c &= box[1, min(ay0, ay1), max(ay0, ay1)]
    if c == 0:
        return False
    ax0 = min(max(int((ox + t0 * dx - bx) * inv_h), 0), div - 1)
    ax1 = min(max(int((ox + t1 * dx - bx) * inv_h), 0), div - 1)
    c &= box[0, min(ax0, ax1), max(ax0, ax1)]
    if c == 0:
        return False
    if (c >> np.uint64((ax0 * div + ay0) * div + az0)) & np.uint64(1):
        return True
    if (c >> np.uint64((ax1 * div + ay1) * div + az1)) & np.uint64(1):
        return True
    if (ax0 != ax1) + (ay0 != ay1) + (az0 != az1) <= 1:
        return True
    return _cells_crossed(c, bx, by, bz, ox, oy, oz, dx, dy, dz, t0, t1, vs, div)
