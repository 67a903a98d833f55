"""Truncated signed distance fused along pixel rays: surfaces localized from many noisy observations.

Each ray (camera centre ``o`` to its end point ``p`` at range ``L``, direction ``u``) is walked with
the one DDA of :mod:`shelfocc.core.raycast.walk` from ``o`` to ``p + h u``, ``h`` the ray's
along-ray truncation. Per voxel it crosses, with ``s`` the distance along the ray of the voxel
centre's projection:

* ``s < L - h`` (in front of the band, the whole voxel): one **free** observation (``free += 1``);
* otherwise, for a ray whose end is a surface observation (``is_hit``): one **SDF sample**
  ``d = c (L - s)`` clamped to ``[-mu, mu]`` (``weight += 1``, ``sdf += d``, ``count += 1``; an
  inverse-variance weight ``(mu_abs / mu)^2`` scored lower on the robustness suite). ``c`` is the cosine
  between the ray and the surface normal at the end point (from the depth map), so ``d`` is the
  distance to the surface *along its normal*: a grazing ray on the road gives the road voxels
  above the hit point small distances, not its long along-ray distance. ``h = mu / c``, capped at
  ``h_max_rel * L``.

The fused ``D = sdf / weight`` of a voxel is the weighted mean signed distance of its centre to
the surface (positive in front); the surface is the nearer side of each zero crossing of ``D`` (see
:func:`tsdf_surface`). Points that noise scatters *behind* a surface fall in voxels whose mean is
negative (the rays that end on the true surface reach ``mu`` behind it), so they are dropped;
the free count keeps the ray-count filter's evidence in front of the band.

Optionally each sample also feeds the noise statistics of the scene (``stats``): the relative
along-ray residual ``r = (L - s) / L`` and its expected spread from the voxel's own extent,
``vs^2 / (12 c^2 L^2)``, of samples with ``c >= 0.5``: the per-voxel variance of ``r`` minus that
term estimates the relative depth noise (see :func:`estimate_relative_noise`).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.checks import _check_points
from shelfocc.core.raycast.threads import _numba_threads, _resolve_threads, kept_zeros
from shelfocc.core.raycast.walk import _INF, _axis_index, _exit_voxel, _flat_start, _setup, _step, _walk_start

_BLOCK = 2048
#: the SDF samples are summed in integer multiples of this (m): exactly, in any order, so that the fused
#: field is the same whatever the number of threads (float sums grouped by thread differ in the last bits)
SDF_QUANTUM = 2.0 ** -20
_INV_QUANTUM = 2.0 ** 20


@njit(cache=True, fastmath=False)
def _tsdf_part(part, num_parts, origins, origin_ids, ends, is_hit, cosines, mu_abs, mu_rel, h_max_rel,
               lower, vs, shape, w, sd, cn, fr, want_free, want_stats, nr, r1, r2, g1, want_w):
    nx, ny, nz = shape[0], shape[1], shape[2]
    nyz = np.int64(ny) * nz
    n_rays = ends.shape[0]
    n_blocks = (n_rays + _BLOCK - 1) // _BLOCK
    n_bad = 0
    for blk in range(part, n_blocks, num_parts):
        for r in range(blk * _BLOCK, min((blk + 1) * _BLOCK, n_rays)):
            oid = origin_ids[r]
            ox = origins[oid, 0]
            oy = origins[oid, 1]
            oz = origins[oid, 2]
            vx = np.float64(ends[r, 0]) - ox
            vy = np.float64(ends[r, 1]) - oy
            vz = np.float64(ends[r, 2]) - oz
            if not (abs(vx) < _INF and abs(vy) < _INF and abs(vz) < _INF):
                n_bad += 1
                continue
            length = np.sqrt(vx * vx + vy * vy + vz * vz)
            if length <= 0.0:
                continue
            ux = vx / length
            uy = vy / length
            uz = vz / length
            c = np.float64(cosines[r])
            mu = mu_abs + mu_rel * length
            h = mu / c if c > 0.0 else _INF
            if h > h_max_rel * length:
                h = h_max_rel * length
            hit = is_hit[r]
            l0 = length
            if not want_free:  # only the band: start the walk where it begins
                if not hit:
                    continue
                skip = length - h if h < length else 0.0
                ox += ux * skip
                oy += uy * skip
                oz += uz * skip
                length -= skip
            seg = length + h if hit else length  # a free-only ray (carve, dynamic) walks to its end point
            dx = ux * seg
            dy = uy * seg
            dz = uz * seg
            ok, ix, iy, iz, s_exit = _setup(ox, oy, oz, dx, dy, dz, 1.0, lower, vs, nx, ny, nz)
            jx, jn_x = _axis_index(ox + dx, lower[0], vs, nx)
            jy, jn_y = _axis_index(oy + dy, lower[1], vs, ny)
            jz, jn_z = _axis_index(oz + dz, lower[2], vs, nz)
            end_inside = jn_x and jn_y and jn_z
            if not ok and not end_inside:
                continue
            if not end_inside:
                jx, jy, jz = _exit_voxel(ox, oy, oz, dx, dy, dz, s_exit, lower, vs, nx, ny, nz)
            stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
                ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
            n = rx + ry + rz
            f, mx, my, mz = _flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
            band_t = (length - h) / seg  # ray parameter where the band starts
            inv_l = 1.0 / l0
            have_s = False  # s: distance along the ray of the current voxel centre's projection
            s = 0.0
            sx = vs * ux * stx
            sy = vs * uy * sty
            sz = vs * uz * stz
            for k in range(n + 1):
                t_leave = min(tx, min(ty, tz))
                if k == n:
                    t_leave = _INF
                if t_leave < band_t:
                    if want_free:  # (a band-only walk starts at the band: never in front of it)
                        fr[np.uint64(f)] += 1
                elif hit:
                    if not have_s:  # centre of voxel f, once per ray; then moved along with the walk
                        fi = f // nyz
                        rem = f - fi * nyz
                        fj = rem // nz
                        fk = rem - fj * nz
                        s = ((lower[0] + (fi + 0.5) * vs - ox) * ux + (lower[1] + (fj + 0.5) * vs - oy) * uy
                             + (lower[2] + (fk + 0.5) * vs - oz) * uz)
                        have_s = True
                    if s < length - h:
                        if want_free:
                            fr[np.uint64(f)] += 1
                    elif s <= length + h:
                        d = c * (length - s)
                        if d > mu:
                            d = mu
                        elif d < -mu:
                            d = -mu
                        if want_w:
                            w[np.uint64(f)] += 1.0
                        sd[np.uint64(f)] += np.int64(np.floor(d * _INV_QUANTUM + 0.5))
                        cn[np.uint64(f)] += 1
                        if want_stats and c >= 0.5:
                            q = (length - s) * inv_l
                            nr[np.uint64(f)] += 1.0
                            r1[np.uint64(f)] += q
                            r2[np.uint64(f)] += q * q
                            g1[np.uint64(f)] += vs * vs / (12.0 * c * c) * inv_l * inv_l
                if k == n:
                    break
                px, py = rx, ry
                _, f, tx, ty, tz, rx, ry, rz = _step(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, _INF)
                if have_s:
                    if rx != px:
                        s += sx
                    elif ry != py:
                        s += sy
                    else:
                        s += sz
    return n_bad


@njit(cache=True, parallel=True, fastmath=False)
def _tsdf_kernel(origins, origin_ids, ends, is_hit, cosines, mu_abs, mu_rel, h_max_rel, lower, vs, shape,
                 w, sd, cn, fr, want_free, want_stats, nr, r1, r2, g1, num_parts, want_w):
    bad = np.zeros(num_parts, dtype=np.int64)
    for part in prange(num_parts):
        if want_stats:
            bad[part] = _tsdf_part(part, num_parts, origins, origin_ids, ends, is_hit, cosines, mu_abs, mu_rel,
                                   h_max_rel, lower, vs, shape, w[part % w.shape[0]], sd[part], cn[part], fr[part],
                                   want_free, True, nr[part], r1[part], r2[part], g1[part], want_w)
        else:
            bad[part] = _tsdf_part(part, num_parts, origins, origin_ids, ends, is_hit, cosines, mu_abs, mu_rel,
                                   h_max_rel, lower, vs, shape, w[part % w.shape[0]], sd[part], cn[part], fr[part],
                                   want_free, False, nr[0], r1[0], r2[0], g1[0], want_w)
    return bad.sum()


@njit(cache=True, parallel=True, fastmath=False)
def _merge_kernel(w, sd, cn, fr, want_w, want_free, weight, sdf, count, free):
    """The parts' sums per voxel, in one pass: ``count``, ``weight`` (``w``'s sum, or the count as float32),
    ``sdf`` (the quanta's sum times :data:`SDF_QUANTUM`, rounded to float32: numpy's
    ``(sd.sum(0) * SDF_QUANTUM).astype(np.float32)``) and ``free``."""
    for v in prange(count.shape[0]):
        c = np.int32(0)
        q = np.int64(0)
        for p in range(cn.shape[0]):
            c += cn[p, v]
            q += sd[p, v]
        count[v] = c
        sdf[v] = np.float32(np.float64(q) * SDF_QUANTUM)
        if want_w:
            a = np.float32(0.0)
            for p in range(w.shape[0]):
                a += w[p, v]
            weight[v] = a
        else:
            weight[v] = np.float32(c)
        if want_free:
            f = np.int32(0)
            for p in range(fr.shape[0]):
                f += fr[p, v]
            free[v] = f


def fuse_tsdf(origins: np.ndarray, origin_ids: np.ndarray, ends: np.ndarray, grid: VoxelGrid, *,
              is_hit: np.ndarray | None = None, cosines: np.ndarray | None = None, mu_abs: float,
              mu_rel: float = 0.0, h_max_rel: float = 0.25, free: bool = True, stats: bool = False,
              num_threads: int | None = None) -> dict:
    """Fuse the truncated signed distance of every ray into ``grid`` (see the module docstring).

    Args:
        origins: ``(M, 3) float64`` camera centres; origin_ids: ``(N,)`` index of each ray's origin.
        ends: ``(N, 3) float32`` end points (unprojected pixels) in the grid's frame.
        is_hit: ``(N,) bool``, False for rays that only carve (no surface at their end: dynamic
            pixels, depths truncated at the range limit); default all True.
        cosines: ``(N,) float32`` ``|cos|`` between each ray and its surface normal, in (0, 1]
            (default 1: the along-ray distance).
        mu_abs, mu_rel: truncation ``mu = mu_abs + mu_rel * L`` (m, along the normal).
        h_max_rel: cap on the along-ray half-width ``mu / c`` of the band, as a fraction of ``L``.
        free: count the free observations (False: walk the bands only, ``free`` stays 0).
        stats: also return the noise statistics (``n_r, sum_r, sum_r2, sum_g`` per voxel).

    Returns:
        dict of ``grid.shape`` arrays: ``weight`` (float32 sum of the sample weights, 1 each), ``sdf``
        (float32 sum of the clamped distances, m, each rounded to :data:`SDF_QUANTUM` and summed exactly:
        the same for any ``num_threads``), ``count`` (int32 samples), ``free``
        (int32 free observations), and with ``stats`` ``n_r``,
        ``sum_r``, ``sum_r2``, ``sum_g`` (float64).
    """
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f'grid must be a VoxelGrid, got {type(grid).__name__}')
    origins = _check_points('origins', origins, (np.float64,))
    ends = _check_points('ends', ends, (np.float32,))
    n = len(ends)
    origin_ids = np.ascontiguousarray(origin_ids, dtype=np.int32)
    if origin_ids.shape != (n,):
        raise ValueError(f'origin_ids must be ({n},), got {origin_ids.shape}')
    if n and (origin_ids.min() < 0 or origin_ids.max() >= len(origins)):
        raise ValueError('origin_ids out of range')
    hit = np.ones(n, np.bool_) if is_hit is None else np.ascontiguousarray(is_hit, dtype=np.bool_)
    cos = np.ones(n, np.float32) if cosines is None else np.ascontiguousarray(cosines, dtype=np.float32)
    if hit.shape != (n,) or cos.shape != (n,):
        raise ValueError(f'is_hit and cosines must be ({n},)')
    if not (mu_abs > 0 and mu_rel >= 0 and h_max_rel > 0):
        raise ValueError('need mu_abs > 0, mu_rel >= 0, h_max_rel > 0')
    threads = _resolve_threads(num_threads)
    parts = max(1, min(threads, (n + _BLOCK - 1) // _BLOCK))
    nvox = grid.num_voxels
    # every sample weighs 1, so a voxel's weight is its sample count, exactly in float32 below 2^24 samples:
    # with fewer rays than that the weights are not summed in the walk but taken from the counts
    want_w = n >= 2 ** 24
    w = np.zeros((parts, nvox) if want_w else (1, 1), np.float32)
    ns = parts if stats else 1
    sv = nvox if stats else 1
    nr, r1, r2, g1 = (np.zeros((ns, sv), np.float64) for _ in range(4))
    shape = np.array(grid.shape, dtype=np.int64)
    weight, sdf = np.empty(nvox, np.float32), np.empty(nvox, np.float32)
    count, free_n = np.empty(nvox, np.int32), np.zeros(nvox, np.int32)
    # the per-part sums (kept between calls: threads.kept_zeros); SDF sums in SDF_QUANTUM units; without free the
    # kernel never counts one
    with _numba_threads(threads), kept_zeros('tsdf_sdf', (parts, nvox), np.int64) as sd, \
            kept_zeros('tsdf_count', (parts, nvox), np.int32) as cn, \
            kept_zeros('tsdf_free', (parts, nvox if free else 1), np.int32) as fr:
        n_bad = _tsdf_kernel(origins, origin_ids, ends, hit, cos, float(mu_abs), float(mu_rel), float(h_max_rel),
                             grid.lower, grid.voxel_size, shape, w, sd, cn, fr, bool(free), bool(stats), nr, r1, r2,
                             g1, parts, want_w)
        if not n_bad:
            _merge_kernel(w, sd, cn, fr, want_w, bool(free), weight, sdf, count, free_n)
    if n_bad:
        raise ValueError(f'ends: {n_bad} of {n} rays have non-finite coordinates')
    del w
    out = {'weight': weight.reshape(grid.shape), 'sdf': sdf.reshape(grid.shape), 'count': count.reshape(grid.shape),
           'free': free_n.reshape(grid.shape)}
    if stats:
        for k, a in (('n_r', nr), ('sum_r', r1), ('sum_r2', r2), ('sum_g', g1)):
            out[k] = a.sum(0).reshape(grid.shape)
    return out


def estimate_relative_noise(fused: dict, min_samples: int = 6) -> tuple[float, int]:
    """Relative depth noise of a scene from the spread of its per-voxel SDF samples.

    Per voxel with at least ``min_samples`` statistics samples, the variance of the relative
    along-ray residual minus its expected spread from the voxel extent; the median over voxels,
    square-rooted. Returns ``(sigma_rel, voxels used)``; ``(0.0, 0)`` without enough samples.
    """
    n = fused['n_r']
    sel = n >= min_samples
    if not sel.any():
        return 0.0, 0
    nn = n[sel]
    mean = fused['sum_r'][sel] / nn
    var = fused['sum_r2'][sel] / nn - mean * mean
    est = var - fused['sum_g'][sel] / nn
    return float(np.sqrt(max(float(np.median(est)), 0.0))), int(sel.sum())


@njit(cache=True, parallel=True)
def _surface_kernel(has, d, shape, out):
    nx, ny, nz = shape[0], shape[1], shape[2]
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if not has[i, j, k]:
                    continue
                dv = d[i, j, k]
                a = abs(dv)
                found = False
                for di in range(-1, 2):
                    ii = i + di
                    if ii < 0 or ii >= nx:
                        continue
                    for dj in range(-1, 2):
                        jj = j + dj
                        if jj < 0 or jj >= ny:
                            continue
                        for dk in range(-1, 2):
                            kk = k + dk
                            if kk < 0 or kk >= nz or not has[ii, jj, kk]:
                                continue
                            dn = d[ii, jj, kk]
                            if (dn < 0.0) != (dv < 0.0) and abs(dn) > a:
                                found = True
                if found:
                    out[i, j, k] = True


def tsdf_surface(weight: np.ndarray, sdf: np.ndarray) -> np.ndarray:
    """``bool`` mask of the voxels the fused surface passes through.

    ``D = sdf / weight`` (voxels without samples are never surface). A voxel is on the surface when
    one of its 26 neighbours with samples has the opposite sign and a larger ``|D|``: of each pair
    of neighbours the zero level lies between, the one nearer to it. The rule compares magnitudes
    of neighbours only, so it holds whatever the scale of ``D`` (a normal estimated too steep or
    too flat from a noisy depth map scales the samples of a ray, not their sign), keeps the
    surface about one voxel thick and closed (an oblique plane too: the 26-neighbourhood).
    """
    has = np.ascontiguousarray(weight > 0)
    d = np.ascontiguousarray(np.where(has, sdf / np.where(has, weight, 1), 0), dtype=np.float32)
    out = np.zeros(has.shape, dtype=np.bool_)
    _surface_kernel(has, d, np.array(has.shape, dtype=np.int64), out)
    return out
