"""Exact voxel ray traversal (Amanatides & Woo) kernels: ray counting, visibility, first hits.

All three kernels walk the voxels a straight segment crosses with the 3D DDA of Amanatides & Woo
("A fast voxel traversal algorithm for ray tracing", 1987), compiled with numba.

Traversal rules (shared by every kernel):

* Voxel indices are ``floor((p - lower) / voxel_size)`` as in :meth:`VoxelGrid.points_to_indices`
  (half-open voxels, the grid's upper faces are outside).
* A segment is clipped to the grid box. An origin outside the grid starts at the voxel where the
  segment enters; an end outside the grid ends at the voxel where it leaves.
* The walk from the start voxel ``s`` to the end voxel ``e`` takes exactly ``|e - s|`` unit steps
  per axis (sum of the three). Which axis steps next is the one whose next voxel boundary is
  nearest along the ray; on an exact tie the higher axis steps first (z before y before x, the
  order of OctoMap's ``computeRayKeys``). The step counts make the walk end in ``floor()``'s end
  voxel by construction, whatever the rounding, so ties at voxel boundaries are deterministic and
  agree with ``floor`` indexing of both end points.
* An axis along which the ray does not move is never stepped.

Performance notes (numba, ``cache=True``; the first call in a fresh checkout compiles for ~15 s):
``count_ray_traversals`` walks ~300 M voxel steps per second per core, parallel over interleaved
blocks of rays, one pair of count buffers per extra thread; ``camera_visibility`` walks each
voxel-to-camera segment backwards from the voxel, so occluded voxels stop at their occluder after a
few steps, skips the walk of a segment that runs deep through an occluder already met (the same
voxel's earlier walks, or a per-camera cache of occluders by image bin), and stops a walk once it is
inside a free box around the camera (~1.9 x fewer CPU-s than walking every segment on label
frames, same answers); ``cast_first_hit`` is parallel over blocks of rays. See
``benchmarks/README.md``.
"""
from __future__ import annotations

import logging

import numba
import numpy as np
from numba import njit, prange

from shelfocc.core.geometry import check_intrinsics, check_rigid
from shelfocc.core.grid import VoxelGrid

logger = logging.getLogger(__name__)

_INF = np.inf
_BIG = 1e30  # cap of the ray parameters of moving axes
_BLOCK = 2048  # rays per work block in count_ray_traversals
_OCC_MAP_BINS = 256  # max image bins per side of camera_visibility's occluder cache
_DEEP = 1e-6  # depth (in voxels) of a segment inside a known occluder for camera_visibility to skip its walk
# Hot array accesses index with np.uint64(...): numba then skips its negative-index wraparound
# test (indices are in range by construction), ~5 % faster walks.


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
    the ray parameter of the first boundary, the parameter per voxel, and the steps to go."""
    stx = _sign(jx - ix)
    sty = _sign(jy - iy)
    stz = _sign(jz - iz)
    tx, dtx = _first_tmax(ox, dx, ix, stx, lower[0], vs)
    ty, dty = _first_tmax(oy, dy, iy, sty, lower[1], vs)
    tz, dtz = _first_tmax(oz, dz, iz, stz, lower[2], vs)
    return stx, sty, stz, tx, ty, tz, dtx, dty, dtz, abs(jx - ix), abs(jy - iy), abs(jz - iz)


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


@njit(cache=True, fastmath=False)
def _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit, use_hit_mask,
                band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape, cp, ch):
    """Serial work of one part: blocks ``part, part + num_parts, ...`` of ``_BLOCK`` rays.
    ``o_vox``, ``o_in``: ``(M, 3)`` floor voxel indices of the origins and whether they are inside."""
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
                    jx = _clamp_index(ox + s_exit * dx, lower[0], vs, nx)
                    jy = _clamp_index(oy + s_exit * dy, lower[1], vs, ny)
                    jz = _clamp_index(oz + s_exit * dz, lower[2], vs, nz)
            stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
                ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
            n = rx + ry + rz
            f = ix * stride_x + iy * stride_y + iz
            fsx = stx * stride_x
            fsy = sty * stride_y
            done = True
            for _ in range(n):
                # the current voxel is left at min(tx, ty, tz); ties step the higher axis
                if tx < ty:
                    if tx < tz:
                        if tx > s_lim:
                            done = False
                            break
                        cp[np.uint64(f)] += 1
                        f += fsx
                        rx -= 1
                        tx = tx + dtx if rx > 0 else _INF
                        continue
                elif ty < tz:
                    if ty > s_lim:
                        done = False
                        break
                    cp[np.uint64(f)] += 1
                    f += fsy
                    ry -= 1
                    ty = ty + dty if ry > 0 else _INF
                    continue
                if tz > s_lim:
                    done = False
                    break
                cp[np.uint64(f)] += 1
                f += stz
                rz -= 1
                tz = tz + dtz if rz > 0 else _INF
            n_steps += n
            if end_inside:
                # the end voxel gets its hit even when the band stopped the passes early
                if hit_here:
                    ch[jx * stride_x + jy * stride_y + jz] += 1
            elif done and s_exit <= s_lim:
                cp[np.uint64(f)] += 1
    return n_bad, n_steps


@njit(cache=True, parallel=True, fastmath=False)
def _count_kernel(origins, o_vox, o_in, origin_ids, ends, end_is_hit, use_hit_mask, band_abs, band_rel,
                  lower, vs, shape, out_p, out_h, extra, num_parts, ray_band, use_ray_band):
    """Parallel over parts; part 0 counts into the outputs, part ``p`` into ``extra[p - 1]``.
    (The parallel function is kept tiny: numba's parfor passes compile slowly on big bodies.)"""
    bad = np.zeros(num_parts, dtype=np.int64)
    steps = np.zeros(num_parts, dtype=np.int64)
    for part in prange(num_parts):
        if part == 0:
            b, n = _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit,
                               use_hit_mask, band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape,
                               out_p, out_h)
        else:
            b, n = _count_part(part, num_parts, origins, o_vox, o_in, origin_ids, ends, end_is_hit,
                               use_hit_mask, band_abs, band_rel, ray_band, use_ray_band, lower, vs, shape,
                               extra[part - 1, 0], extra[part - 1, 1])
        bad[part] = b
        steps[part] = n
    return bad.sum(), steps.sum()


@njit(cache=True, parallel=True, fastmath=False)
def _merge_kernel(out, extra, which):
    n = out.shape[0]
    for v in prange(n):
        acc = out[v]
        for t in range(extra.shape[0]):
            acc += extra[t, which, v]
        out[v] = acc


def _check_points(name, arr, dtypes):
    arr = np.asarray(arr)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f'{name} must be (N, 3), got shape {arr.shape}')
    if arr.dtype not in dtypes:
        arr = arr.astype(dtypes[0])
    return np.ascontiguousarray(arr)


def _resolve_threads(num_threads):
    if num_threads is None:
        return numba.get_num_threads()
    num_threads = int(num_threads)
    if num_threads < 1:
        raise ValueError(f'num_threads must be >= 1, got {num_threads}')
    return min(num_threads, numba.config.NUMBA_NUM_THREADS)


def count_ray_traversals(origins, origin_ids, ends, grid, *, end_is_hit=None, band_abs=0.0,
                         band_rel=0.0, ray_band=None, num_threads=None, out=None, return_steps=False):
    """Count per voxel the rays that pass through it and the rays that end in it.

    Per ray, every voxel from the origin's voxel up to but excluding the end voxel gets a pass and
    the end voxel gets a hit (OctoMap's ``computeRayKeys`` plus the end key; a ray whose origin
    and end share a voxel only hits). Each segment is clipped to the grid box: an origin outside
    starts where the segment enters; an end outside gives no hit and passes up to the voxel where
    the segment leaves. See the module docstring for the traversal and tie rules.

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
    if end_is_hit is None:
        hit_mask = np.ones(1, dtype=np.bool_)
        use_hit_mask = False
    else:
        hit_mask = np.ascontiguousarray(end_is_hit, dtype=np.bool_)
        if hit_mask.shape != (ends.shape[0],):
            raise ValueError(f'end_is_hit must be ({ends.shape[0]},), got {hit_mask.shape}')
        use_hit_mask = True
    band_abs = float(band_abs)
    band_rel = float(band_rel)
    if not (band_abs >= 0 and band_rel >= 0):
        raise ValueError(f'bands must be >= 0, got band_abs={band_abs}, band_rel={band_rel}')

    if ray_band is None:
        band_arr = np.zeros(1, dtype=np.float32)
        use_ray_band = False
    else:
        band_arr = np.ascontiguousarray(ray_band, dtype=np.float32)
        if band_arr.shape != (ends.shape[0],):
            raise ValueError(f'ray_band must be ({ends.shape[0]},), got {band_arr.shape}')
        if not np.all(band_arr >= 0):
            raise ValueError('ray_band must be finite and >= 0')
        use_ray_band = True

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
    extra = np.zeros((parts - 1, 2, nvox), dtype=np.int32)
    o_vox, o_in = grid.points_to_indices(origins)  # same floor() as the kernel's end voxels
    o_vox = np.ascontiguousarray(np.where(o_in[:, None], o_vox, 0))
    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        n_bad, steps = _count_kernel(origins, o_vox, o_in, origin_ids, ends, hit_mask, use_hit_mask,
                                     band_abs, band_rel, grid.lower, grid.voxel_size, shape, out_p,
                                     out_h, extra, parts, band_arr, use_ray_band)
        if parts > 1:
            _merge_kernel(out_p, extra, 0)
            _merge_kernel(out_h, extra, 1)
    finally:
        numba.set_num_threads(prev)
    if n_bad:
        raise ValueError(f'ends: {n_bad} of {len(ends)} rays have non-finite coordinates')
    if return_steps:
        return out + (int(steps),)
    return out


@njit(cache=True)
def _segment_blocked(occ, px, py, pz, i, j, k, ox, oy, oz, cam_inside, cx_, cy_, cz_, boxes, cam, lower, vs, nx,
                     ny, nz):
    """Whether the segment from the camera ``o`` to the point ``p`` inside voxel ``(i, j, k)``
    meets an occupied voxel strictly between the start voxel (the camera's own voxel
    ``(cx_, cy_, cz_)`` when ``cam_inside``, else the voxel where the segment enters the grid, which
    counts) and the target voxel.

    The walk goes backwards, from the target towards the camera: the voxels crossed are the same,
    and occluded voxels (under the ground, inside or behind objects) meet their occluder after a
    few steps instead of after the whole free stretch in front of the camera.

    ``boxes[cam] (6,) int64``: ``x0, x1, y0, y1, z0, z1``, inclusive index ranges of a box around the
    camera's voxel whose other voxels are all free (all -5 for none): once the walk, whose indices
    move monotonically towards the camera's voxel, is inside it on all axes, it stays there, and the
    segment is not blocked.

    Returns ``(blocked, wx, wy, wz)``: the occupied voxel met first (from the target) when blocked.
    """
    dx = ox - px
    dy = oy - py
    dz = oz - pz
    if cam_inside:
        jx, jy, jz = cx_, cy_, cz_
    else:  # walk up to the voxel where the segment (seen from the target) leaves the grid
        _, _, _, _, s_exit = _setup(px, py, pz, dx, dy, dz, 1.0, lower, vs, nx, ny, nz)
        jx = _clamp_index(px + s_exit * dx, lower[0], vs, nx)
        jy = _clamp_index(py + s_exit * dy, lower[1], vs, ny)
        jz = _clamp_index(pz + s_exit * dz, lower[2], vs, nz)
    ix, iy, iz = np.int64(i), np.int64(j), np.int64(k)
    stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
        px, py, pz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
    n = rx + ry + rz
    last = n - 1 if cam_inside else n  # the camera's own voxel is not checked
    x0, x1, y0, y1, z0, z1 = boxes[cam, 0], boxes[cam, 1], boxes[cam, 2], boxes[cam, 3], boxes[cam, 4], boxes[cam, 5]
    inside = ((x0 <= ix) & (ix <= x1)) + ((y0 <= iy) & (iy <= y1)) + ((z0 <= iz) & (iz <= z1))
    if inside == 3:
        return False, ix, iy, iz
    ex = x0 if stx > 0 else x1  # the index at which an axis enters the box
    ey = y0 if sty > 0 else y1
    ez = z0 if stz > 0 else z1
    for step in range(last):
        if tx < ty:
            if tx < tz:
                ix += stx
                rx -= 1
                tx = tx + dtx if rx > 0 else _INF
                if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
                    return True, ix, iy, iz
                if ix == ex:
                    inside += 1
                    if inside == 3:
                        return False, ix, iy, iz
                continue
        elif ty < tz:
            iy += sty
            ry -= 1
            ty = ty + dty if ry > 0 else _INF
            if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
                return True, ix, iy, iz
            if iy == ey:
                inside += 1
                if inside == 3:
                    return False, ix, iy, iz
            continue
        iz += stz
        rz -= 1
        tz = tz + dtz if rz > 0 else _INF
        if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
            return True, ix, iy, iz
        if iz == ez:
            inside += 1
            if inside == 3:
                return False, ix, iy, iz
    return False, ix, iy, iz


@njit(cache=True, parallel=True, fastmath=False)
def _visibility_kernel(occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw, max_range,
                       boxes, occ_map, bin_scale, out):
    for i in prange(occ.shape[0]):
        _visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                          max_range, boxes, occ_map, bin_scale, out)


@njit(cache=True, fastmath=False)
def _visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                      max_range, boxes, occ_map, bin_scale, out):
    """Visibility of the voxels ``out[i]`` (one x slice). ``occ_map (T, C, Hb, Wb, 3) int32``: per
    thread slot and camera, the last occluder found for a target seen in each image bin of
    ``1 / bin_scale`` pixels (-1: none); a thread may read a slot another writes: every use is
    checked (:func:`_voxel_seen`), so any value gives the same answer."""
    nx, ny, nz = occ.shape
    n_cams = grid2cam.shape[0]
    tid = numba.get_thread_id() % occ_map.shape[0]
    hb = occ_map.shape[2]
    wb = occ_map.shape[3]
    col = np.empty((n_cams, 3))  # m[r, 0] * cx + m[r, 1] * cy of the column, the same rounding as the full sum
    cx = lower[0] + (i + 0.5) * vs
    for j in range(ny):
        cy = lower[1] + (j + 0.5) * vs
        for c in range(n_cams):
            for r in range(3):
                col[c, r] = grid2cam[c, r, 0] * cx + grid2cam[c, r, 1] * cy
        for k in range(nz):
            cz = lower[2] + (k + 0.5) * vs
            for c in range(n_cams):
                pz = col[c, 2] + grid2cam[c, 2, 2] * cz + grid2cam[c, 2, 3]
                if not pz > 0.0:
                    continue
                px = col[c, 0] + grid2cam[c, 0, 2] * cz + grid2cam[c, 0, 3]
                py = col[c, 1] + grid2cam[c, 1, 2] * cz + grid2cam[c, 1, 3]
                u = (cam2img[c, 0, 0] * px + cam2img[c, 0, 1] * py + cam2img[c, 0, 2] * pz) / pz
                v = (cam2img[c, 1, 0] * px + cam2img[c, 1, 1] * py + cam2img[c, 1, 2] * pz) / pz
                if not (u >= 0.0 and u < image_hw[c, 1] and v >= 0.0 and v < image_hw[c, 0]):
                    continue
                if max_range > 0.0 and px * px + py * py + pz * pz > max_range * max_range:
                    continue
                bu = min(np.int64(u * bin_scale), wb - 1)
                bv = min(np.int64(v * bin_scale), hb - 1)
                seen, wx, wy, wz = _voxel_seen(occ, np.int64(occ_map[tid, c, bv, bu, 0]),
                                               np.int64(occ_map[tid, c, bv, bu, 1]),
                                               np.int64(occ_map[tid, c, bv, bu, 2]), cam_centres[c, 0],
                                               cam_centres[c, 1], cam_centres[c, 2], cam_in[c], cam_vox[c, 0],
                                               cam_vox[c, 1], cam_vox[c, 2], boxes, c, cx, cy, cz, i, j, k, lower, vs,
                                               nx, ny, nz)
                if wx >= 0:
                    occ_map[tid, c, bv, bu, 0] = wx
                    occ_map[tid, c, bv, bu, 1] = wy
                    occ_map[tid, c, bv, bu, 2] = wz
                if seen:
                    out[i, j, k] = True
                    break


@njit(cache=True)
def _free_box(occ, cix, ciy, ciz):
    """``(6,) int64`` inclusive index ranges ``x0, x1, y0, y1, z0, z1`` of a box around voxel
    ``c`` whose other voxels are all free: grown one layer at a time, each side in turn, while the
    new layer is free (a maximal box, not the largest)."""
    nx, ny, nz = occ.shape
    b = np.array([cix, cix, ciy, ciy, ciz, ciz], dtype=np.int64)
    grow = True
    while grow:
        grow = False
        for side in range(6):
            a = side // 2
            n = nx if a == 0 else (ny if a == 1 else nz)
            layer = b[side] - 1 if side % 2 == 0 else b[side] + 1
            if layer < 0 or layer >= n:
                continue
            lo = b.copy()
            lo[2 * a] = layer
            lo[2 * a + 1] = layer
            free = True
            for x in range(lo[0], lo[1] + 1):
                for y in range(lo[2], lo[3] + 1):
                    for z in range(lo[4], lo[5] + 1):
                        if occ[x, y, z]:
                            free = False
                            break
                    if not free:
                        break
                if not free:
                    break
            if free:
                b[side] = layer
                grow = True
    return b


@njit(cache=True, fastmath=False)
def _passes_deep(px, py, pz, ivx, ivy, ivz, wx, wy, wz, lower, vs):
    """Whether the segment ``p + s d``, ``0 <= s <= 1`` (``iv = 1 / d`` per axis, inf where
    ``d == 0``) crosses voxel ``w`` shrunk by ``_DEEP * vs`` on every side over a positive length.
    Such a segment runs at least ``_DEEP * vs`` (4e-7 m for 0.4 m voxels) inside ``w``, far beyond
    the walk's rounding (relative 1e-13 of the segment parameter), so the walk of that segment
    certainly visits ``w``."""
    m = _DEEP * vs
    s0 = 0.0
    s1 = 1.0
    for a in range(3):
        if a == 0:
            p, iv, w = px, ivx, wx
        elif a == 1:
            p, iv, w = py, ivy, wy
        else:
            p, iv, w = pz, ivz, wz
        lo = lower[a] + w * vs + m
        hi = lower[a] + (w + 1) * vs - m
        if iv == _INF:  # not moving along this axis
            if not (p > lo and p < hi):
                return False
            continue
        u0 = (lo - p) * iv
        u1 = (hi - p) * iv
        if u0 > u1:
            u0, u1 = u1, u0
        if u0 > s0:
            s0 = u0
        if u1 < s1:
            s1 = u1
    return s1 > s0


@njit(cache=True, fastmath=False)
def _voxel_seen(occ, kx, ky, kz, ox, oy, oz, cam_inside, cix, ciy, ciz, boxes, cam, cx, cy, cz, i, j, k, lower, vs,
                nx, ny, nz):
    """Whether the camera at ``o`` sees voxel ``(i, j, k)``: the segment to the centre of one of
    the voxel's faces that face the camera (just inside the voxel), or to its centre, crosses no
    occupied voxel before it. Face targets matter for surfaces: the segment to the centre of a road
    voxel under a grazing view runs through the neighbouring road voxels, the one to its top face
    does not.

    Shortcut with the same answer as walking every segment: a segment that runs deep through a
    known occupied voxel (:func:`_passes_deep`) other than the target is blocked without a walk
    (an occluder is never the camera's own voxel, which is not checked). Known are ``k`` (an
    occluder found for a nearby direction of this camera, ``kx < 0`` if none; checked to be
    occupied) and the occluders of this voxel's earlier walks; the centre goes first. A hidden
    voxel then mostly costs no walk or one instead of up to four.

    Returns ``(seen, wx, wy, wz)``: ``w`` the occluder of the last walk that was blocked
    (``wx = -1`` if none).
    """
    use_k = kx >= 0
    if use_k:
        use_k = occ[np.uint64(kx), np.uint64(ky), np.uint64(kz)] and not (kx == i and ky == j and kz == k)
    n_occ = 0
    w0x = w0y = w0z = w1x = w1y = w1z = w2x = w2y = w2z = np.int64(-1)
    h = 0.5 * vs * (1.0 - 1e-6)
    for a in range(4):  # the centre, then the faces turned to the camera
        fx, fy, fz = cx, cy, cz
        if a == 1:
            if abs(ox - cx) <= h:
                continue
            fx = cx + h if ox > cx else cx - h
        elif a == 2:
            if abs(oy - cy) <= h:
                continue
            fy = cy + h if oy > cy else cy - h
        elif a == 3:
            if abs(oz - cz) <= h:
                continue
            fz = cz + h if oz > cz else cz - h
        if use_k or n_occ > 0:
            dx = ox - fx
            dy = oy - fy
            dz = oz - fz
            ivx = 1.0 / dx if dx != 0.0 else _INF
            ivy = 1.0 / dy if dy != 0.0 else _INF
            ivz = 1.0 / dz if dz != 0.0 else _INF
            if use_k and _passes_deep(fx, fy, fz, ivx, ivy, ivz, kx, ky, kz, lower, vs):
                continue
            if n_occ > 0 and _passes_deep(fx, fy, fz, ivx, ivy, ivz, w0x, w0y, w0z, lower, vs):
                continue
            if n_occ > 1 and _passes_deep(fx, fy, fz, ivx, ivy, ivz, w1x, w1y, w1z, lower, vs):
                continue
            if n_occ > 2 and _passes_deep(fx, fy, fz, ivx, ivy, ivz, w2x, w2y, w2z, lower, vs):
                continue
        blocked, wx, wy, wz = _segment_blocked(occ, fx, fy, fz, i, j, k, ox, oy, oz, cam_inside, cix, ciy, ciz,
                                               boxes, cam, lower, vs, nx, ny, nz)
        if not blocked:
            return True, w0x, w0y, w0z
        if n_occ == 0:
            w0x, w0y, w0z = wx, wy, wz
        elif n_occ == 1:
            w1x, w1y, w1z = wx, wy, wz
        else:
            w2x, w2y, w2z = wx, wy, wz
        n_occ += 1
    if n_occ == 0:
        return False, np.int64(-1), np.int64(-1), np.int64(-1)
    if n_occ == 1:
        return False, w0x, w0y, w0z
    if n_occ == 2:
        return False, w1x, w1y, w1z
    return False, w2x, w2y, w2z


def camera_visibility(occupied, grid, cam2grid, cam2img, image_hw, *, max_range=None, num_threads=None):
    """Camera visibility of every voxel of a label grid (sampled at each voxel, not per pixel).

    A voxel is visible when its centre projects inside the image of at least one camera
    (``z > 0``, ``0 <= u < W``, ``0 <= v < H`` in the pixel-centre convention of
    :mod:`shelfocc.core.geometry`; within ``max_range`` metres of the camera centre if given) and
    the traversal from that camera's centre to the centre of one of the voxel's faces that face
    the camera (or to the voxel centre) meets no occupied voxel strictly before the voxel itself:
    the first occupied voxel on a ray is visible, including surface voxels seen at grazing angles
    (the segment to a road voxel's centre crosses its neighbours, the one to its top face does
    not). The camera's own voxel is skipped (a camera inside an occupied voxel, e.g. an
    ego-vehicle voxel, still sees out); for a camera outside the grid the voxel where the segment
    enters counts like any other.

    Args:
        occupied: ``(X, Y, Z) bool`` occupancy of ``grid``.
        grid: :class:`~shelfocc.core.grid.VoxelGrid`.
        cam2grid: ``(C, 4, 4)`` camera-to-grid-frame transforms (OpenCV camera frame).
        cam2img: ``(C, 3, 3)`` (or ``(C, 4, 4)``) intrinsics; image_hw: ``(C, 2) int`` image
            height and width.
        max_range: optional range limit in metres.
        num_threads: numba threads to use (default: numba's current setting).

    Returns:
        ``(X, Y, Z) bool``.

    The answer is that of walking every target segment; walks are skipped only where the result is
    certain (see :func:`_voxel_seen`, :func:`_segment_blocked`). Extra memory: an occluder cache of
    ``12 * C * Hb * Wb`` bytes per thread (image bins of ``max(2, max(H, W) / 256)`` pixels: 1.6 MB
    for 6 cameras of 400 x 225).
    """
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f'grid must be a VoxelGrid, got {type(grid).__name__}')
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != grid.shape:
        raise ValueError(f'occupied must have the grid shape {grid.shape}, got {occ.shape}')
    cam2grid = np.asarray(cam2grid, dtype=np.float64)
    cam2img = np.asarray(cam2img, dtype=np.float64)
    image_hw = np.asarray(image_hw)
    if cam2grid.ndim != 3 or cam2grid.shape[1:] != (4, 4):
        raise ValueError(f'cam2grid must be (C, 4, 4), got {cam2grid.shape}')
    n_cams = cam2grid.shape[0]
    if cam2img.shape == (n_cams, 4, 4):
        cam2img = cam2img[:, :3, :3]
    if cam2img.shape != (n_cams, 3, 3):
        raise ValueError(f'cam2img must be ({n_cams}, 3, 3) or ({n_cams}, 4, 4), got {cam2img.shape}')
    if image_hw.shape != (n_cams, 2):
        raise ValueError(f'image_hw must be ({n_cams}, 2), got {image_hw.shape}')
    grid2cam = np.stack([np.linalg.inv(check_rigid(m, f'cam2grid[{c}]')) for c, m in enumerate(cam2grid)]) \
        if n_cams else np.zeros((0, 4, 4))
    ks = np.stack([check_intrinsics(k, f'cam2img[{c}]') for c, k in enumerate(cam2img)]) \
        if n_cams else np.zeros((0, 3, 3))
    centres = np.ascontiguousarray(cam2grid[:, :3, 3])
    cam_vox, cam_in = grid.points_to_indices(centres)
    cam_vox = np.ascontiguousarray(np.where(cam_in[:, None], cam_vox, 0))
    rng = -1.0 if max_range is None else float(max_range)
    if max_range is not None and not rng > 0:
        raise ValueError(f'max_range must be positive, got {max_range}')
    out = np.zeros(grid.shape, dtype=np.bool_)
    threads = _resolve_threads(num_threads)
    # occluder cache: image bins of >= 2 pixels, at most _OCC_MAP_BINS per side
    side = int(image_hw.max()) if n_cams else 1
    bin_px = max(2.0, side / _OCC_MAP_BINS)
    shape_b = (threads, n_cams, int(np.ceil(image_hw[:, 0].max() / bin_px)) if n_cams else 1,
               int(np.ceil(image_hw[:, 1].max() / bin_px)) if n_cams else 1, 3)
    occ_map = np.full(shape_b, -1, dtype=np.int32)
    boxes = np.full((n_cams, 6), -5, dtype=np.int64)
    for c in range(n_cams):
        if cam_in[c]:
            boxes[c] = _free_box(occ, *cam_vox[c])
    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        _visibility_kernel(occ, grid.lower, grid.voxel_size, np.ascontiguousarray(grid2cam), centres,
                           cam_vox, cam_in, np.ascontiguousarray(ks), image_hw.astype(np.float64), rng,
                           boxes, occ_map, 1.0 / bin_px, out)
    finally:
        numba.set_num_threads(prev)
    return out


@njit(cache=True, parallel=True, fastmath=False)
def _first_hit_kernel(occ_flat, shape, lower, vs, origins, dirs, hit, dist):
    n_blocks = (origins.shape[0] + _BLOCK - 1) // _BLOCK
    for b in prange(n_blocks):
        _first_hit_block(b * _BLOCK, min((b + 1) * _BLOCK, origins.shape[0]), occ_flat, shape, lower,
                         vs, origins, dirs, hit, dist)


@njit(cache=True, fastmath=False)
def _first_hit_block(r0, r1, occ_flat, shape, lower, vs, origins, dirs, hit, dist):
    """First hits of rays ``r0 .. r1 - 1``."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    stride_x = np.int64(ny) * nz
    stride_y = np.int64(nz)
    for r in range(r0, r1):
        ox = origins[r, 0]
        oy = origins[r, 1]
        oz = origins[r, 2]
        dx = dirs[r, 0]
        dy = dirs[r, 1]
        dz = dirs[r, 2]
        hit[r] = -1
        ok, ix, iy, iz, s_exit = _setup(ox, oy, oz, dx, dy, dz, _INF, lower, vs, nx, ny, nz)
        if not ok:
            dist[r] = np.nan
            continue
        dist[r] = s_exit
        jx = _clamp_index(ox + s_exit * dx, lower[0], vs, nx)
        jy = _clamp_index(oy + s_exit * dy, lower[1], vs, ny)
        jz = _clamp_index(oz + s_exit * dz, lower[2], vs, nz)
        stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
            ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
        n = rx + ry + rz
        f = ix * stride_x + iy * stride_y + iz
        fsx = stx * stride_x
        fsy = sty * stride_y
        found = False
        for _ in range(n):
            if occ_flat[np.uint64(f)]:
                hit[r] = f
                dist[r] = min(tx, min(ty, tz))  # where the ray leaves this voxel
                found = True
                break
            if tx < ty:
                if tx < tz:
                    f += fsx
                    rx -= 1
                    tx = tx + dtx if rx > 0 else _INF
                    continue
            elif ty < tz:
                f += fsy
                ry -= 1
                ty = ty + dty if ry > 0 else _INF
                continue
            f += stz
            rz -= 1
            tz = tz + dtz if rz > 0 else _INF
        if not found and occ_flat[np.uint64(f)]:
            hit[r] = f  # the exit voxel; dist stays at the grid exit


def cast_first_hit(occupied, grid, origins, directions, *, num_threads=None):
    """First occupied voxel along each ray.

    Args:
        occupied: ``(X, Y, Z) bool`` occupancy of ``grid``.
        grid: :class:`~shelfocc.core.grid.VoxelGrid`.
        origins: ``(R, 3) float64`` ray origins in the grid's frame (may lie outside the grid: the
            ray then starts where it enters).
        directions: ``(R, 3) float64`` directions (normalised here; must be non-zero).
        num_threads: numba threads to use (default: numba's current setting).

    Returns:
        ``(hit_index (R,) int64`` C-order flat index of the first occupied voxel or -1,
        ``distance (R,) float64``: distance in metres from the origin to where the ray exits
        that voxel, or to where it leaves the grid when nothing is hit; NaN for rays that miss
        the grid entirely).
    """
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f'grid must be a VoxelGrid, got {type(grid).__name__}')
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != grid.shape:
        raise ValueError(f'occupied must have the grid shape {grid.shape}, got {occ.shape}')
    origins = _check_points('origins', origins, (np.float64,))
    dirs = _check_points('directions', directions, (np.float64,))
    if dirs.shape != origins.shape:
        raise ValueError(f'directions {dirs.shape} and origins {origins.shape} differ in shape')
    norm = np.linalg.norm(dirs, axis=1)
    if not np.all(np.isfinite(origins)) or not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise ValueError('origins/directions: non-finite values or zero-length directions')
    dirs = dirs / norm[:, None]
    hit = np.empty(len(origins), dtype=np.int64)
    dist = np.empty(len(origins), dtype=np.float64)
    prev = numba.get_num_threads()
    numba.set_num_threads(_resolve_threads(num_threads))
    try:
        _first_hit_kernel(occ.reshape(-1), np.array(grid.shape, dtype=np.int64), grid.lower,
                          grid.voxel_size, origins, dirs, hit, dist)
    finally:
        numba.set_num_threads(prev)
    return hit, dist
