"""The 3D DDA voxel walk of Amanatides & Woo, shared by every ray kernel of :mod:`shelfocc.core.raycast`.

A walk goes from a start voxel ``i`` to an end voxel ``j`` along the segment ``o + s d``. Its state is,
per axis, the step sign ``st`` (-1, 0, 1), the ray parameter ``t`` of the next voxel boundary, the
parameter ``dt`` per voxel, and the steps ``r`` still to go; :func:`_walk_start` sets it up and
:func:`_step` takes one step. The kernels keep their own voxel index (flat or per axis) and move it
along the axis :func:`_step` returns.

Traversal rules (shared by every kernel):

* Voxel indices are ``floor((p - lower) / voxel_size)`` as in :meth:`VoxelGrid.points_to_indices`
  (half-open voxels, the grid's upper faces are outside).
* A segment is clipped to the grid box (:func:`_setup`). An origin outside the grid starts at the
  voxel where the segment enters; an end outside the grid ends at the voxel where it leaves
  (:func:`_exit_voxel`).
* The walk from the start voxel ``s`` to the end voxel ``e`` takes exactly ``|e - s|`` unit steps
  per axis (sum of the three). Which axis steps next is the one whose next voxel boundary is
  nearest along the ray; on an exact tie the higher axis steps first (z before y before x, the
  order of OctoMap's ``computeRayKeys``). The step counts make the walk end in ``floor()``'s end
  voxel by construction, whatever the rounding, so ties at voxel boundaries are deterministic and
  agree with ``floor`` indexing of both end points.
* An axis along which the ray does not move is never stepped.

Hot array accesses in the kernels index with ``np.uint64(...)``: numba then skips its
negative-index wraparound test (indices are in range by construction), ~5 % faster walks.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf
_BIG = 1e30  # cap of the ray parameters of moving axes


@njit(cache=True)
def _axis_index(x, lower, vs, n):
    """Unclamped floor index of coordinate ``x`` and whether it lies in ``[0, n)``."""
    i = np.floor((x - lower) / vs)
    if i >= 0.0 and i < n:
        return np.int64(i), True
    return np.int64(0), False


@njit(cache=True)
def _clamp_index(x, lower, vs, n):
    """Floor index of ``x`` clamped into ``[0, n - 1]`` (for points on or near the grid box)."""
    i = np.floor((x - lower) / vs)
    if not i >= 0.0:  # also catches NaN
        return np.int64(0)
    if i > n - 1:
        return np.int64(n - 1)
    return np.int64(i)


@njit(cache=True)
def _clip(o, d, lo, up, inside_axis, s0, s1):
    """Slab-clip the parameter interval ``[s0, s1]`` of ``o + s d`` to ``[lo, up]`` on one axis."""
    if d == 0.0:
        if not inside_axis:
            return 1.0, 0.0  # empty
        return s0, s1
    a = (lo - o) / d
    b = (up - o) / d
    if a > b:
        a, b = b, a
    if a > s0:
        s0 = a
    if b < s1:
        s1 = b
    return s0, s1


@njit(cache=True)
def _setup(ox, oy, oz, dx, dy, dz, s_max, lower, vs, nx, ny, nz):
    """Clip ``o + s d`` (``0 <= s <= s_max``) to the grid and find its start voxel.

    Returns ``(ok, sx, sy, sz, s_exit)``: ``ok`` False when the (half-open) grid box is missed or
    only touched; start voxel indices (in range even then); the parameter where the segment
    leaves the box (<= ``s_max``).
    """
    ix, inx = _axis_index(ox, lower[0], vs, nx)
    iy, iny = _axis_index(oy, lower[1], vs, ny)
    iz, inz = _axis_index(oz, lower[2], vs, nz)
    s0 = 0.0
    s1 = s_max
    s0, s1 = _clip(ox, dx, lower[0], lower[0] + nx * vs, inx, s0, s1)
    s0, s1 = _clip(oy, dy, lower[1], lower[1] + ny * vs, iny, s0, s1)
    s0, s1 = _clip(oz, dz, lower[2], lower[2] + nz * vs, inz, s0, s1)
    if inx and iny and inz:
        return True, ix, iy, iz, max(s1, 0.0)
    # the start voxel is always valid (clamped), so that a caller that knows the end is inside
    # can walk even if rounding made the clipped interval empty
    s0 = min(s0, s_max)
    ix = _clamp_index(ox + s0 * dx, lower[0], vs, nx)
    iy = _clamp_index(oy + s0 * dy, lower[1], vs, ny)
    iz = _clamp_index(oz + s0 * dz, lower[2], vs, nz)
    return s0 < s1, ix, iy, iz, s1


@njit(cache=True)
def _exit_voxel(ox, oy, oz, dx, dy, dz, s_exit, lower, vs, nx, ny, nz):
    """Voxel ``(jx, jy, jz)`` (clamped into the grid) where ``o + s d`` leaves the grid, at the
    parameter ``s_exit`` that :func:`_setup` returns."""
    jx = _clamp_index(ox + s_exit * dx, lower[0], vs, nx)
    jy = _clamp_index(oy + s_exit * dy, lower[1], vs, ny)
    jz = _clamp_index(oz + s_exit * dz, lower[2], vs, nz)
    return jx, jy, jz


@njit(cache=True)
def _first_tmax(o, d, i, step, lower, vs):
    """Ray parameter of the first voxel boundary crossed along one axis, and the spacing."""
    if step == 0:
        return _INF, _INF
    if d == 0.0:  # unreachable in exact arithmetic; step at once rather than never
        return 0.0, 0.0
    if step > 0:
        bound = lower + (i + 1) * vs
    else:
        bound = lower + i * vs
    t = (bound - o) / d
    dt = vs / abs(d)
    # keep the parameters of a moving axis finite, so that an axis whose steps are used up (set to
    # inf) is never chosen over it, whatever the input (huge or subnormal coordinates)
    if not t < _BIG:
        t = _BIG if t > 0.0 else 0.0
    if not dt < _BIG:
        dt = _BIG
    return t, dt


@njit(cache=True)
def _sign(v):
    if v > 0:
        return np.int64(1)
    if v < 0:
        return np.int64(-1)
    return np.int64(0)


@njit(cache=True)
def _walk_start(ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs):
    """DDA state of a walk from voxel ``i`` to voxel ``j`` along ``o + s d``: per axis the step sign,
    the ray parameter of the first boundary, the parameter per voxel, and the steps to go.

    Returns ``(stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz)``; the walk takes
    ``rx + ry + rz`` calls of :func:`_step` (voxel moves from :func:`_flat_start`).
    """
    stx = _sign(jx - ix)
    sty = _sign(jy - iy)
    stz = _sign(jz - iz)
    tx, dtx = _first_tmax(ox, dx, ix, stx, lower[0], vs)
    ty, dty = _first_tmax(oy, dy, iy, sty, lower[1], vs)
    tz, dtz = _first_tmax(oz, dz, iz, stz, lower[2], vs)
    return stx, sty, stz, tx, ty, tz, dtx, dty, dtz, abs(jx - ix), abs(jy - iy), abs(jz - iz)


@njit(cache=True)
def _flat_start(ix, iy, iz, stx, sty, stz, ny, nz):
    """C-order flat index ``f`` of voxel ``i`` in a grid of ``(_, ny, nz)`` voxels and the moves
    ``(mx, my, mz)`` of ``f`` per step along each axis (step signs ``st``), for :func:`_step`."""
    stride_x = np.int64(ny) * nz
    stride_y = np.int64(nz)
    return ix * stride_x + iy * stride_y + iz, stx * stride_x, sty * stride_y, stz


@njit(inline='always')
def _step(v, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, t_stop):
    """One step of the walk: the voxel after the current one, and the walk state after the step.

    The axis that steps is the one whose next boundary is nearest: the walk leaves the current
    voxel at ``min(tx, ty, tz)``; on an exact tie the higher axis steps. The voxel ``v`` (a flat
    index) moves by that axis' ``m``; the axis' boundary moves on by ``dt``, or to inf once its
    steps are used up, so that it is never chosen again. The walk stops instead (``ok`` False, the
    state unchanged) where it would leave the voxel at a parameter beyond ``t_stop`` (``_INF``:
    never; numba folds the test away). Inlined by numba into each kernel's loop.

    Returns ``(ok, v, tx, ty, tz, rx, ry, rz)``: whether it stepped, the next voxel, the boundaries
    and the steps to go after the step.
    """
    if tx < ty:
        if tx < tz:
            if tx > t_stop:
                return False, v, tx, ty, tz, rx, ry, rz
            rx -= 1
            return True, v + mx, (tx + dtx if rx > 0 else _INF), ty, tz, rx, ry, rz
    elif ty < tz:
        if ty > t_stop:
            return False, v, tx, ty, tz, rx, ry, rz
        ry -= 1
        return True, v + my, tx, (ty + dty if ry > 0 else _INF), tz, rx, ry, rz
    if tz > t_stop:
        return False, v, tx, ty, tz, rx, ry, rz
    rz -= 1
    return True, v + mz, tx, ty, (tz + dtz if rz > 0 else _INF), rx, ry, rz
