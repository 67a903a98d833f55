"""The walks of :func:`~shelfocc.core.raycast.counting.count_ray_traversals` with the sub-voxel test: a voxel with a
sub-voxel mask (:func:`~shelfocc.core.subvoxel.subvoxel_masks`) gets a pass only from a ray whose chord through it
crosses one of its marks (:func:`~shelfocc.core.subvoxel.chord_crosses_marks`). The unguarded walk
(:func:`_walk_free_sub`) and the guarded one (:func:`_walk_sub`) follow :mod:`shelfocc.core.raycast.counting`'s
plain walks (its module docstring: an unguarded walk is checked at its end and walked again guarded if it fails).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from shelfocc.core.raycast.walk import _INF, _step
from shelfocc.core.subvoxel import chord_crosses_marks


@njit(inline='always')
def _walk_free_sub(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, n, s_lim, t_in, has_mask, sub_mask, ox, oy, oz,
                   dx, dy, dz, lower, vs, sub_div, sub_box, stride_x, stride_y, delta):
    """:func:`~shelfocc.core.raycast.counting._walk_free` with the sub-voxel test of :func:`_walk_sub`: a voxel with a
    mask (``has_mask``, one byte per voxel: the walk reads the 8-byte masks of the few voxels that have one only)
    gets its pass only where the chord from ``t_in`` (where the walk entered it) to where it leaves it crosses one
    of its marks. A voxel without a mask (most: ~2 of the ~40 voxels of a static ray of a 40-frame sequence have
    one) takes the plain walk's step, which also keeps the parameter where the walk leaves it (the next voxel's
    ``t_in``), so the test costs the plain walk a byte read per step. Adds ``delta`` per pass (-1 takes back the
    passes of the same walk: the same steps, the same tests). Returns ``(steps taken, last voxel, the parameter
    where the walk entered it)``."""
    # the axis branches are spelled out (here and below) as in counting._walk_free: one inlined step per axis, the
    # walk's hot loop, rather than a helper that returns the whole walk state
    rem = n
    while rem > 0:
        if has_mask[np.uint64(f)]:
            if tx < ty:
                if tx < tz:
                    axis = 0
                    t_out = tx
                else:
                    axis = 2
                    t_out = tz
            elif ty < tz:
                axis = 1
                t_out = ty
            else:
                axis = 2
                t_out = tz
            if t_out > s_lim:  # the voxel is left inside the band: no pass, nor for the voxels after it
                return n - rem, f, t_in
            x = f // stride_x
            y = (f - x * stride_x) // stride_y
            if chord_crosses_marks(sub_mask[np.uint64(f)], lower[0] + x * vs, lower[1] + y * vs,
                                   lower[2] + (f - x * stride_x - y * stride_y) * vs, ox, oy, oz, dx, dy, dz,
                                   t_in, t_out, vs, sub_div, sub_box):
                cp[np.uint64(f)] += delta
            t_in = t_out
            if axis == 0:
                f += mx
                tx += dtx
            elif axis == 1:
                f += my
                ty += dty
            else:
                f += mz
                tz += dtz
            rem -= 1
            continue
        if tx < ty:
            if tx < tz:
                if tx > s_lim:
                    return n - rem, f, t_in
                cp[np.uint64(f)] += delta
                f += mx
                t_in = tx
                tx += dtx
                rem -= 1
                continue
        elif ty < tz:
            if ty > s_lim:
                return n - rem, f, t_in
            cp[np.uint64(f)] += delta
            f += my
            t_in = ty
            ty += dty
            rem -= 1
            continue
        if tz > s_lim:
            return n - rem, f, t_in
        cp[np.uint64(f)] += delta
        f += mz
        t_in = tz
        tz += dtz
        rem -= 1
    return n, f, t_in


@njit(inline='always')
def _entry_param(tx, ty, tz, dtx, dty, dtz, stx, sty, stz):
    """The ray parameter where a walk enters its first voxel (the origin, or the grid's face)."""
    t_in = 0.0
    if stx != 0:
        t_in = max(t_in, tx - dtx)
    if sty != 0:
        t_in = max(t_in, ty - dty)
    if stz != 0:
        t_in = max(t_in, tz - dtz)
    return t_in


@njit(cache=True, fastmath=False)
def _walk_sub(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, ix, iy, iz, stx, sty, stz, s_lim, ox, oy, oz,
              dx, dy, dz, lower, vs, cp, sub_mask, sub_div, sub_box):
    """The walk of one ray with the sub-voxel test: like the plain walk (a pass per voxel left before the
    band), but a voxel with a mask gets its pass only where the chord crosses one of its marks
    (:func:`~shelfocc.core.subvoxel.chord_crosses_marks`, on the chord from where the walk enters the voxel
    to where it leaves it). The voxel's indices are the start's plus the steps taken per axis
    (``i + st * (r0 - r)``), so no division of the flat index is needed.

    Returns ``(done, f, t_in)``: whether the walk reached its end voxel, the voxel it stopped in, and the
    parameter where it entered that voxel."""
    t_in = _entry_param(tx, ty, tz, dtx, dty, dtz, stx, sty, stz)
    rx0, ry0, rz0 = rx, ry, rz
    for _ in range(rx + ry + rz):
        t_out = min(tx, min(ty, tz))  # the axis _step takes has this parameter (see walk._step)
        if t_out > s_lim:  # the voxel is left inside the band: no pass, nor for the voxels after it
            return False, f, t_in
        m = sub_mask[np.uint64(f)]
        if m == 0 or chord_crosses_marks(m, lower[0] + (ix + stx * (rx0 - rx)) * vs,
                                         lower[1] + (iy + sty * (ry0 - ry)) * vs,
                                         lower[2] + (iz + stz * (rz0 - rz)) * vs,
                                         ox, oy, oz, dx, dy, dz, t_in, t_out, vs, sub_div, sub_box):
            cp[np.uint64(f)] += 1
        t_in = t_out
        _, f, tx, ty, tz, rx, ry, rz = _step(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, _INF)
    return True, f, t_in
