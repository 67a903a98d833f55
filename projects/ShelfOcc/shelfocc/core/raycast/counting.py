"""Ray-traversal counting: per voxel, the rays that pass through it and the rays that end in it.

OctoMap's ``computeRayKeys`` plus the end key, with an optional tolerance band before the end point;
the walk is :mod:`shelfocc.core.raycast.walk`'s. Parallel over interleaved blocks of rays, one pair of count
buffers per extra thread.

A ray is first walked *unguarded* (:func:`_walk_free`; with the sub-voxel test
:func:`~shelfocc.core.raycast.sub_walk._walk_free_sub`): the nearest boundary steps, with no per-axis step counts.
In exact arithmetic that is the guarded walk of :func:`~shelfocc.core.raycast.walk._step` (an axis whose steps are
used up has its next boundary beyond the segment's end); with rounding, an unguarded walk can step an axis once too
often near a tie. Each axis only moves one way, so that shows at the walk's last voxel: after all ``n`` steps it is
the end voxel exactly when no axis stepped too often (per axis, after a band's early stop). A walk that fails the
check is undone (:func:`_undo_free`; the same walk with ``delta=-1``) and walked again guarded. The counts are the
guarded walk's, bit for bit; the unguarded loop skips the step counts' bookkeeping (~10 % more steps per second),
and with the sub-voxel test reads a byte per voxel (whether it has a mask) rather than its 8-byte mask (~15 % less
time on the static rays of a 40-frame sequence; inlined, that walk makes the ray loop bigger, and the plain walk
runs ~7 % slower for it), and a voxel without a mask takes the plain step (~10 % less again: 7.5 -> 6.6-6.9 CPU-s
for the 18.5 M static rays of bench_engine's 40-frame input on one thread, one-off A/B).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.checks import _check_points
from shelfocc.core.raycast.sub_walk import _entry_param, _walk_free_sub, _walk_sub
from shelfocc.core.raycast.threads import _numba_threads, _resolve_threads, thread_counts
from shelfocc.core.raycast.walk import _INF, _axis_index, _exit_voxel, _flat_start, _setup, _step, _walk_start
from shelfocc.core.subvoxel import box_masks, chord_crosses_marks

_BLOCK = 2048  # rays per work block


@njit(inline='always')
def _walk_free(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, n, s_lim):
    """The unguarded walk (module docstring) of up to ``n`` steps from voxel ``f``, a pass into ``cp`` for each
    voxel it leaves; it stops where the voxel is left beyond ``s_lim`` (``_INF``: never; numba folds the test
    away). Same tie rule as :func:`~shelfocc.core.raycast.walk._step`. Returns ``(steps taken, last voxel)``.

    A count-down ``while`` loop rather than ``for k in range(n)``: LLVM unrolls the latter by four with a remainder
    loop, which walks of a few dozen steps pay for (plain path 6-9 % more steps per CPU-s on bench_raycast's rays in
    three of four interleaved one-off A/Bs on one thread, none in the fourth, the same counts; with a band about the
    same)."""
    rem = n
    while rem > 0:
        if tx < ty:
            if tx < tz:
                if tx > s_lim:
                    return n - rem, f
                cp[np.uint64(f)] += 1
                f += mx
                tx += dtx
                rem -= 1
                continue
        elif ty < tz:
            if ty > s_lim:
                return n - rem, f
            cp[np.uint64(f)] += 1
            f += my
            ty += dty
            rem -= 1
            continue
        if tz > s_lim:
            return n - rem, f
        cp[np.uint64(f)] += 1
        f += mz
        tz += dtz
        rem -= 1
    return n, f


@njit(cache=True)
def _undo_free(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, k):
    """Take back the passes of the first ``k`` steps of an unguarded walk from voxel ``f`` (the rare walk that
    failed its check)."""
    for _ in range(k):
        cp[np.uint64(f)] -= 1
        if tx < ty:
            if tx < tz:
                f += mx
                tx += dtx
                continue
        elif ty < tz:
            f += my
            ty += dty
            continue
        f += mz
        tz += dtz


@njit(inline='always')
def _free_walk_ok(f, k, n, f_end, ix, iy, iz, stx, sty, stz, rx, ry, rz, stride_x, stride_y):
    """Whether an unguarded walk that took ``k`` of its ``n`` steps to voxel ``f`` stepped no axis more often
    than its count ``r``: at the end voxel after all steps; per axis after an early stop."""
    if k == n:
        return f == f_end
    x = f // stride_x
    y = (f - x * stride_x) // stride_y
    z = f - x * stride_x - y * stride_y
    return (x - ix) * stx <= rx and (y - iy) * sty <= ry and (z - iz) * stz <= rz


@njit(cache=True, fastmath=False)
def _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit, use_hit_mask,
                band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape, cp, ch, sub_mask, sub_div,
                sub_box, has_mask, use_sub):
    """Serial work of one part: blocks ``part, part + num_parts, ...`` of ``_BLOCK`` rays.
    ``o_vox``, ``o_in``: ``(M, 3)`` floor voxel indices of the origins and whether they are inside.
    ``use_sub`` (``sub_div > 0``): a voxel whose ``sub_mask`` is set gets a pass only from rays crossing a set
    sub-cell. It is a compile-time constant (:func:`_make_count_kernel`): each value compiles a loop of its own,
    without the other path's code (the plain path's loop ran 7-12 % faster for it on bench_raycast's rays, interleaved
    one-off A/B on one thread; the sub-voxel path's about the same)."""
    need_band = band_abs > 0.0 or band_rel > 0.0 or use_ray_band
    nx, ny, nz = shape[0], shape[1], shape[2]
    stride_x = np.int64(ny) * nz
    stride_y = np.int64(nz)
    n_rays = ends.shape[0]
    n_blocks = (n_rays + _BLOCK - 1) // _BLOCK
    n_bad = 0
    n_steps = 0
    for blk in range(part, n_blocks, num_parts):
        r_end = min((blk + 1) * _BLOCK, n_rays)
        for r in range(blk * _BLOCK, r_end):
            oid = origin_ids[r]
            ox = origins[oid, 0]
            oy = origins[oid, 1]
            oz = origins[oid, 2]
            ex = np.float64(ends[r, 0])
            ey = np.float64(ends[r, 1])
            ez = np.float64(ends[r, 2])
            dx = ex - ox
            dy = ey - oy
            dz = ez - oz
            if not (abs(dx) < _INF and abs(dy) < _INF and abs(dz) < _INF):  # NaN fails too
                n_bad += 1
                continue
            hit_here = True
            if use_hit_mask:
                hit_here = end_is_hit[r]
            s_lim = _INF
            if need_band:
                length = np.sqrt(dx * dx + dy * dy + dz * dz)
                band = band_abs + band_rel * length
                if use_ray_band:
                    band += ray_band[r]
                if band > 0.0:
                    s_lim = 1.0 - band / length if length > 0.0 else -_INF
            jx, e_in_x = _axis_index(ex, lower[0], vs, nx)
            jy, e_in_y = _axis_index(ey, lower[1], vs, ny)
            jz, e_in_z = _axis_index(ez, lower[2], vs, nz)
            end_inside = e_in_x and e_in_y and e_in_z
            s_exit = 1.0
            if end_inside and o_in[oid]:  # the common case needs no clipping
                ix = o_vox[oid, 0]
                iy = o_vox[oid, 1]
                iz = o_vox[oid, 2]
            else:
                ok, ix, iy, iz, s_exit = _setup(ox, oy, oz, dx, dy, dz, 1.0, lower, vs, nx, ny, nz)
                if not ok and not end_inside:
                    continue
                if not end_inside:  # passes up to the voxel where the segment leaves the grid
                    jx, jy, jz = _exit_voxel(ox, oy, oz, dx, dy, dz, s_exit, lower, vs, nx, ny, nz)
            stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
                ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
            n = rx + ry + rz
            f, mx, my, mz = _flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
            done = True
            n_pass = n
            if use_sub:  # the sub-voxel test: a voxel with a mask is passed only through its marks; unguarded
                # first, checked at its end, as below
                f0 = f
                t_in = _entry_param(tx, ty, tz, dtx, dty, dtz, stx, sty, stz)
                k, f, t_in = _walk_free_sub(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, n, s_lim, t_in, has_mask,
                                            sub_mask, ox, oy, oz, dx, dy, dz, lower, vs, sub_div, sub_box, stride_x,
                                            stride_y, 1)
                done = k == n
                if not _free_walk_ok(f, k, n, jx * stride_x + jy * stride_y + jz, ix, iy, iz, stx, sty, stz,
                                     rx, ry, rz, stride_x, stride_y):
                    _walk_free_sub(cp, f0, mx, my, mz, tx, ty, tz, dtx, dty, dtz, k, _INF,
                                   _entry_param(tx, ty, tz, dtx, dty, dtz, stx, sty, stz), has_mask, sub_mask, ox, oy,
                                   oz, dx, dy, dz, lower, vs, sub_div, sub_box, stride_x, stride_y, -1)
                    done, f, t_in = _walk_sub(f0, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, ix, iy, iz, stx,
                                              sty, stz, s_lim, ox, oy, oz, dx, dy, dz, lower, vs, cp, sub_mask,
                                              sub_div, sub_box)
            else:  # unguarded first, checked at its end (module docstring)
                f0 = f
                if s_lim == _INF:  # no band: the loop needs no test of its own (numba folds the stop test away)
                    k, f = _walk_free(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, n, _INF)
                else:  # a voxel left inside the band gets no pass, nor do the voxels after it
                    k, f = _walk_free(cp, f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, n, s_lim)
                if not _free_walk_ok(f, k, n, jx * stride_x + jy * stride_y + jz, ix, iy, iz, stx, sty, stz,
                                     rx, ry, rz, stride_x, stride_y):
                    _undo_free(cp, f0, mx, my, mz, tx, ty, tz, dtx, dty, dtz, k)
                    f = f0
                    k = n
                    for q in range(n):
                        stepped, g, tx, ty, tz, rx, ry, rz = _step(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx,
                                                                   ry, rz, s_lim)
                        if not stepped:
                            k = q
                            break
                        cp[np.uint64(f)] += 1
                        f = g
                done = k == n
                n_pass = k
            n_steps += n if use_sub else n_pass
            if end_inside:
                # the end voxel gets its hit even when the band stopped the passes early
                if hit_here:
                    ch[jx * stride_x + jy * stride_y + jz] += 1
            elif done and s_exit <= s_lim:
                if use_sub:
                    m = sub_mask[np.uint64(f)]
                    if m == 0 or chord_crosses_marks(m, lower[0] + jx * vs, lower[1] + jy * vs, lower[2] + jz * vs,
                                                     ox, oy, oz, dx, dy, dz, t_in, s_exit, vs, sub_div, sub_box):
                        cp[np.uint64(f)] += 1
                else:
                    cp[np.uint64(f)] += 1
    return n_bad, n_steps


def _make_count_kernel(use_sub: bool):
    """The parallel counting kernel with the sub-voxel switch ``use_sub`` fixed at compile time: numba freezes a
    closure's variables as constants, so each value compiles a ray loop of its own without the other path's code
    (:func:`_count_part`), and its cache entry is its own (numba keys a closure's cache on its variables). Unlike a
    ``literally`` argument, a fixed value sends no call through numba's compile path once the kernel is loaded
    (``tests/core/test_raycast.py::test_count_ray_traversals_dispatch_is_direct``)."""

    @njit(cache=True, parallel=True, fastmath=False)
    def count_kernel(origins, o_vox, o_in, origin_ids, ends, end_is_hit, use_hit_mask, band_abs, band_rel,
                     lower, vs, shape, out_p, out_h, extra, num_parts, ray_band, use_ray_band, sub_mask, sub_div,
                     sub_box, has_mask):
        """Parallel over parts; part 0 counts into the outputs, part ``p`` into ``extra[p - 1]``.
        (The parallel function is kept tiny: numba's parfor passes compile slowly on big bodies.)"""
        bad = np.zeros(num_parts, dtype=np.int64)
        steps = np.zeros(num_parts, dtype=np.int64)
        for part in prange(num_parts):
            if part == 0:
                b, n = _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit,
                                   use_hit_mask, band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape,
                                   out_p, out_h, sub_mask, sub_div, sub_box, has_mask, use_sub)
            else:
                b, n = _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit,
                                   use_hit_mask, band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape,
                                   extra[part - 1, 0], extra[part - 1, 1], sub_mask, sub_div, sub_box, has_mask,
                                   use_sub)
            bad[part] = b
            steps[part] = n
        return bad.sum(), steps.sum()

    return count_kernel


#: the counting kernel of each value of the sub-voxel switch
_COUNT_KERNELS = {False: _make_count_kernel(False), True: _make_count_kernel(True)}


@njit(cache=True, parallel=True, fastmath=False)
def _merge_kernel(out, extra, which):
    n = out.shape[0]
    for v in prange(n):
        acc = out[v]
        for t in range(extra.shape[0]):
            acc += extra[t, which, v]
        out[v] = acc


def _per_ray(values, n: int, dtype, name: str) -> tuple:
    """``(array, given)`` of an optional per-ray ``(n,)`` argument; a 1-element dummy when ``None``."""
    if values is None:
        return np.zeros(1, dtype=dtype), False
    arr = np.ascontiguousarray(values, dtype=dtype)
    if arr.shape != (n,):
        raise ValueError(f'{name} must be ({n},), got {arr.shape}')
    return arr, True


def count_ray_traversals(origins: np.ndarray, origin_ids: np.ndarray, ends: np.ndarray, grid: VoxelGrid, *,
                         end_is_hit: np.ndarray | None = None, band_abs: float = 0.0, band_rel: float = 0.0,
                         ray_band: np.ndarray | None = None, num_threads: int | None = None,
                         out: tuple[np.ndarray, np.ndarray] | None = None,
                         sub_mask: np.ndarray | None = None, sub_div: int = 4,
                         return_steps: bool = False) -> tuple:
    """Count per voxel the rays that pass through it and the rays that end in it.

    Per ray, every voxel from the origin's voxel up to but excluding the end voxel gets a pass and
    the end voxel gets a hit (OctoMap's ``computeRayKeys`` plus the end key; a ray whose origin
    and end share a voxel only hits). Each segment is clipped to the grid box: an origin outside
    starts where the segment enters; an end outside gives no hit and passes up to the voxel where
    the segment leaves. See :mod:`shelfocc.core.raycast.walk` for the traversal and tie rules.

    Memory: besides the two ``int32`` outputs (``8 * X * Y * Z`` bytes), each thread beyond the
    first accumulates into its own pair of count buffers (another ``8 * X * Y * Z`` bytes per
    extra thread: 288 MB per thread for a 1500 x 1500 x 16 grid); they are summed at the end.

    Args:
        origins: ``(M, 3) float64`` ray origins (camera centres) in the grid's frame.
        origin_ids: ``(N,) int32`` index into ``origins`` of each ray (other integer types are
            converted, which costs a copy).
        ends: ``(N, 3) float32`` ray end points (unprojected pixels) in the grid's frame; other
            dtypes are converted to float32 (a copy; float64 ends are rounded to float32, so the
            kernel compiles once).
        grid: :class:`~shelfocc.core.grid.VoxelGrid` (any range; the traversal clips each segment
            to the grid box).
        end_is_hit: optional ``(N,) bool``; False for rays truncated by a range limit, whose end
            voxel gets a pass-free "no hit" (nothing is counted there). Default all True.
        band_abs, band_rel: tolerance band before the end point, ``band = band_abs + band_rel * L``
            with ``L = |end - origin|``: a voxel the ray leaves at distance greater than ``L - band``
            gets no pass. 0, 0 reproduces OctoMap's computeRayKeys + end key exactly.
        ray_band: optional ``(N,) float32`` per-ray band (m) added to the above, e.g. from the
            local surface orientation (a grazing ray travels far inside its surface's voxels).
        num_threads: numba threads to use (default: numba's current setting).
        out: optional ``(passes, hits)`` C-contiguous ``int32`` arrays of ``grid.shape`` to add
            the counts into (accumulating over several calls without new output buffers).
        sub_mask: optional ``(X * Y * Z,) uint64`` sub-voxel masks (``fusion.subvoxel_masks`` with
            ``div=sub_div``): a voxel whose mask is set gets a pass only from rays that cross one of
            its set sub-cells (exactly: ``subvoxel.chord_crosses_marks``), so a ray that skims
            a voxel its surface only partly fills (a wall off the grid's axes, a barrier's top) does
            not count against it. Voxels with an empty mask count every pass. Hits are unchanged.
        sub_div: sub-cells per voxel edge of ``sub_mask``.
        return_steps: also return the number of voxel steps walked (for benchmarks).

    Returns:
        ``(passes, hits)``, two ``int32`` arrays of ``grid.shape`` (``out`` itself when given;
        ``+ (steps,)`` with ``return_steps``).

    Raises:
        ValueError: wrong shapes, ``origin_ids`` out of range, negative bands, or non-finite
            coordinates (the message gives the number of bad rays).
    """
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f'grid must be a VoxelGrid, got {type(grid).__name__}')
    origins = _check_points('origins', origins, (np.float64,))
    ends = _check_points('ends', ends, (np.float32,))
    origin_ids = np.asarray(origin_ids)
    if origin_ids.shape != (ends.shape[0],):
        raise ValueError(f'origin_ids must be ({ends.shape[0]},) like ends, got {origin_ids.shape}')
    if not np.issubdtype(origin_ids.dtype, np.integer):
        raise ValueError(f'origin_ids must be integers, got {origin_ids.dtype}')
    if len(origin_ids) and (origin_ids.min() < 0 or origin_ids.max() >= len(origins)):
        raise ValueError(f'origin_ids must lie in [0, {len(origins)}), got '
                         f'[{origin_ids.min()}, {origin_ids.max()}]')
    origin_ids = np.ascontiguousarray(origin_ids, dtype=np.int32)
    if not np.all(np.isfinite(origins)):
        raise ValueError('origins: non-finite coordinates')
    hit_mask, use_hit_mask = _per_ray(end_is_hit, ends.shape[0], np.bool_, 'end_is_hit')
    band_abs = float(band_abs)
    band_rel = float(band_rel)
    if not (band_abs >= 0 and band_rel >= 0):
        raise ValueError(f'bands must be >= 0, got band_abs={band_abs}, band_rel={band_rel}')

    band_arr, use_ray_band = _per_ray(ray_band, ends.shape[0], np.float32, 'ray_band')
    if use_ray_band and not np.all(band_arr >= 0):
        raise ValueError('ray_band must be finite and >= 0')

    if sub_mask is None:
        sub_arr, sub_div, has_mask = np.zeros(1, np.uint64), 0, np.zeros(1, np.bool_)
    else:
        sub_arr = np.ascontiguousarray(sub_mask, dtype=np.uint64).reshape(-1)
        if sub_arr.shape != (grid.num_voxels,):
            raise ValueError(f'sub_mask must have {grid.num_voxels} entries (one per voxel), got {sub_arr.shape}')
        sub_div = int(sub_div)
        if not 2 <= sub_div <= 4:
            raise ValueError(f'sub_div must be 2, 3 or 4, got {sub_div}')
        has_mask = sub_arr != 0
    threads = _resolve_threads(num_threads)
    shape = np.array(grid.shape, dtype=np.int64)
    nvox = grid.num_voxels
    parts = max(1, min(threads, (len(ends) + _BLOCK - 1) // _BLOCK))
    if out is None:
        out = (np.zeros(grid.shape, dtype=np.int32), np.zeros(grid.shape, dtype=np.int32))
    else:
        out = tuple(out)
        if len(out) != 2 or any(not isinstance(a, np.ndarray) or a.shape != grid.shape or a.dtype != np.int32
                                or not a.flags.c_contiguous for a in out):
            raise ValueError(f'out must be two C-contiguous int32 arrays of shape {grid.shape}')
    out_p = out[0].reshape(-1)  # views: the kernels add into the caller's arrays
    out_h = out[1].reshape(-1)
    o_vox, o_in = grid.points_to_indices(origins)  # same floor() as the kernel's end voxels
    o_vox = np.ascontiguousarray(np.where(o_in[:, None], o_vox, 0))
    with _numba_threads(threads), thread_counts(parts - 1, nvox) as extra:
        n_bad, steps = _COUNT_KERNELS[sub_div > 0](origins, o_vox, o_in, origin_ids, ends, hit_mask, use_hit_mask,
                                                   band_abs, band_rel, grid.lower, grid.voxel_size, shape, out_p,
                                                   out_h, extra, parts, band_arr, use_ray_band, sub_arr, sub_div,
                                                   box_masks(max(sub_div, 2)), has_mask)
        if parts > 1:
            _merge_kernel(out_p, extra, 0)
            _merge_kernel(out_h, extra, 1)
    if n_bad:
        raise ValueError(f'ends: {n_bad} of {len(ends)} rays have non-finite coordinates')
    if return_steps:
        return out + (int(steps),)
    return out
