"""Depth self-calibration: per-image depth scale factors estimated from the scene's own multi-view consensus.

Monocular and multi-view depth models err by a factor per image (a scale bias) on top of per-pixel
noise. With known poses the images of a sequence see the same surfaces from different places, so
each image's scale is observable: fuse every image's rays into one truncated signed distance field
(:func:`~shelfocc.core.raycast.tsdf.fuse_tsdf`), read at each end point ``p`` of an image the
consensus distance ``D(p)`` to the fused surface (positive in front of it), and turn it into the
relative along-ray offset ``q = D(p) / (c L)`` (``c`` the cosine between the ray and the surface normal,
``L`` the range): a pixel whose depth is a factor ``1 + q`` too short lies ``q L`` along its ray in
front of the surface. The image's factor is ``1 + median(q)`` over its rays.

The engine fuses the **along-ray** distance (unit cosines): its zero level is the same surface, and it
needs no surface normals, which real depth maps give badly (on the LiDAR renders of the real-geometry
case, fronto-parallel discs, normal-projected distances biased the factors by ~1 %). Only the offsets
of grazing rays are left out, selected by the depth map's normal, since an error ``e`` of the
along-ray field is an along-ray error ``e / c`` there.

Every image's own rays are part of the consensus, which pulls each estimate towards 1 by about the
image's share of the samples; the estimate is therefore iterated (re-fused with the corrected
depths). The engine (``SceneLabeler.calibrate_depth``) calibrates the images against each other and
keeps their common scale (the median factor is 1): from forward motion the absolute scale is barely
observable, and left free it drifts.

Frames: all inputs in one frame (the global frame of the fusion grid).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from shelfocc.core.grid import VoxelGrid


def surface_offsets(fused: dict | tuple, grid: VoxelGrid, origins: np.ndarray, origin_ids: np.ndarray, ends: np.ndarray,
                    cosines: np.ndarray, *, mu_abs: float, mu_rel: float, min_samples: int = 3,
                    saturation: float = 0.9, min_cos: float = 0.5) -> np.ndarray:
    """Relative along-ray offset of each end point to the fused surface.

    Args:
        fused: output of :func:`~shelfocc.core.raycast.tsdf.fuse_tsdf` on ``grid`` (``weight``, ``sdf``,
            ``count``), fused with the truncation ``mu = mu_abs + mu_rel * L`` given here, or its
            :func:`mean_field`.
        grid: the fusion grid.
        origins: ``(M, 3) float64`` camera centres; origin_ids: ``(N,)`` the origin of each ray.
        ends: ``(N, 3) float32`` end points.
        cosines: ``(N,) float32`` ``|cos|`` between each ray and its surface normal, in (0, 1].
        mu_abs, mu_rel: the truncation of ``fused`` (m, along the normal).
        min_samples: voxels with fewer SDF samples give no offset.
        saturation: a mean distance beyond ``saturation * mu`` means no surface near the point (an
            outlier, or a surface seen by this image alone): no offset.
        min_cos: rays more grazing than this give no offset (an error ``e`` of the fused distance is an
            along-ray error ``e / c``).

    ``D(p)`` is interpolated trilinearly between the 8 voxel centres around ``p``; all 8 need
    ``min_samples``.

    Returns:
        ``(N,) float32`` ``q = D(p) / (c L)``: the factor ``1 + q`` moves the end point onto the fused
        surface along its ray; NaN where unknown (end outside the grid, too few samples, saturated,
        grazing).
    """
    origins = np.asarray(origins, dtype=np.float64)
    ends = np.asarray(ends, dtype=np.float32)
    n = len(ends)
    if ends.ndim != 2 or ends.shape[1] != 3:
        raise ValueError(f'ends must be (N, 3), got {ends.shape}')
    origin_ids = np.asarray(origin_ids)
    cosines = np.asarray(cosines, dtype=np.float32)
    if origin_ids.shape != (n,) or cosines.shape != (n,):
        raise ValueError(f'origin_ids and cosines must be ({n},)')
    if n and (origin_ids.min() < 0 or origin_ids.max() >= len(origins)):
        raise ValueError('origin_ids out of range')
    mean, count = mean_field(fused, grid)
    q = np.empty(n, np.float32)
    _offsets_kernel(mean, count,
                    np.array(grid.shape, np.int64), grid.lower.astype(np.float64), float(grid.voxel_size),
                    origins, np.ascontiguousarray(origin_ids, dtype=origin_ids.dtype if origin_ids.dtype == np.int32
                                                  else np.int64), np.ascontiguousarray(ends),
                    np.ascontiguousarray(cosines), float(mu_abs), float(mu_rel), int(min_samples),
                    float(saturation), float(min_cos), q)
    return q


@njit(cache=True, fastmath=False)
def _trilinear(mean, count, shape, lower, vs, x, y, z, min_samples):
    """``(ok, D)``: the field trilinear between the 8 voxel centres around ``(x, y, z)``; not ok outside the
    grid or where a centre has fewer than ``min_samples`` samples (the surfaces of a scene sit at fixed
    places inside their voxels: the nearest centre's value would bias whole images)."""
    ny, nz = shape[1], shape[2]
    ux = (x - lower[0]) / vs - 0.5
    uy = (y - lower[1]) / vs - 0.5
    uz = (z - lower[2]) / vs - 0.5
    if not (0.0 <= ux < shape[0] - 1 and 0.0 <= uy < shape[1] - 1 and 0.0 <= uz < shape[2] - 1):  # NaN too
        return False, 0.0
    bx, by, bz = np.int64(np.floor(ux)), np.int64(np.floor(uy)), np.int64(np.floor(uz))
    fx, fy, fz = ux - bx, uy - by, uz - bz
    d = 0.0
    for corner in range(8):
        cx, cy, cz = (corner >> 2) & 1, (corner >> 1) & 1, corner & 1
        f = ((bx + cx) * ny + by + cy) * nz + bz + cz
        if count[f] < min_samples:
            return False, 0.0
        d += ((fx if cx else 1.0 - fx) * (fy if cy else 1.0 - fy) * (fz if cz else 1.0 - fz)) * mean[f]
    return True, d


@njit(cache=True, parallel=True, fastmath=False)
def _offsets_kernel(mean, count, shape, lower, vs, origins, origin_ids, ends, cosines, mu_abs, mu_rel,
                    min_samples, saturation, min_cos, q):
    for r in prange(ends.shape[0]):
        q[r] = np.nan
        c = cosines[r]
        if not c >= min_cos:
            continue
        ok, d = _trilinear(mean, count, shape, lower, vs, np.float64(ends[r, 0]), np.float64(ends[r, 1]),
                           np.float64(ends[r, 2]), min_samples)
        if not ok:
            continue
        o = origins[origin_ids[r]]
        length = np.sqrt((ends[r, 0] - o[0]) ** 2 + (ends[r, 1] - o[1]) ** 2 + (ends[r, 2] - o[2]) ** 2)
        if length > 0.0 and abs(d) < saturation * (mu_abs + mu_rel * length):
            q[r] = d / (c * length)


@njit(cache=True, parallel=True, fastmath=False)
def _field_at_kernel(mean, count, shape, lower, vs, points, min_samples, out):
    for r in prange(points.shape[0]):
        ok, d = _trilinear(mean, count, shape, lower, vs, np.float64(points[r, 0]), np.float64(points[r, 1]),
                           np.float64(points[r, 2]), min_samples)
        out[r] = d if ok else np.nan


def field_at(fused: dict | tuple, grid: VoxelGrid, points: np.ndarray, min_samples: int = 1) -> np.ndarray:
    """The fused mean distance ``D(p)`` at each point, trilinear between the 8 voxel centres around it.

    Args:
        fused: :func:`~shelfocc.core.raycast.tsdf.fuse_tsdf` output on ``grid`` (``weight``, ``sdf``, ``count``),
            or its :func:`mean_field`.
        grid: the fusion grid; points: ``(N, 3)`` in its frame.
        min_samples: each of the 8 centres needs this many samples.

    Returns:
        ``(N,) float32``, NaN where a centre lacks samples or the point is outside the grid's centres.
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must be (N, 3), got {points.shape}')
    mean, count = mean_field(fused, grid)
    out = np.empty(len(points), np.float32)
    _field_at_kernel(mean, count, np.array(grid.shape, np.int64), np.asarray(grid.lower, np.float64),
                     float(grid.voxel_size), points, int(min_samples), out)
    return out


def mean_field(fused: dict | tuple, grid: VoxelGrid) -> tuple[np.ndarray, np.ndarray]:
    """``(mean distance (V,) float32, samples (V,) int32)`` of a fused field, flat: ``sdf / weight`` (0 where no
    samples) and ``count``. :func:`surface_offsets` and :func:`field_at` take it in place of the fused dict, so
    that a field read several times (in chunks, or by several readers) is formed once."""
    if isinstance(fused, tuple):
        mean, count = fused
        if mean.shape != (grid.num_voxels,) or count.shape != (grid.num_voxels,):
            raise ValueError(f'a mean field must be two ({grid.num_voxels},) arrays, got {mean.shape}, {count.shape}')
        return mean, count
    weight, count = fused['weight'].reshape(-1), fused['count'].reshape(-1)
    if weight.size != grid.num_voxels:
        raise ValueError(f'fused fields have {weight.size} voxels, the grid {grid.num_voxels}')
    has = weight > 0
    mean = np.where(has, fused['sdf'].reshape(-1) / np.where(has, weight, 1), 0.0).astype(np.float32)
    return np.ascontiguousarray(mean), np.ascontiguousarray(count, dtype=np.int32)


def per_view_median(values: np.ndarray, view_ids: np.ndarray, num_views: int) -> tuple[np.ndarray, np.ndarray]:
    """Median of the finite ``values`` of each view: ``(medians (V,) float64, NaN where none; counts (V,))``."""
    return ViewMedians(view_ids, num_views)(values)


class ViewMedians:
    """Per-view medians of many value arrays over the same ``(N,)`` view ids: the ids are sorted once.

    ``ViewMedians(view_ids, num_views)(values)`` -> ``(medians (V,) float64, NaN where a view has no finite
    value; counts of finite values (V,) int64)``.
    """

    def __init__(self, view_ids: np.ndarray, num_views: int):
        view_ids = np.asarray(view_ids)
        if view_ids.ndim != 1:
            raise ValueError(f'view_ids must be 1-D, got {view_ids.shape}')
        if len(view_ids) and (view_ids.min() < 0 or view_ids.max() >= num_views):
            raise ValueError(f'view ids out of [0, {num_views})')
        self.n = len(view_ids)
        self.num_views = int(num_views)
        #: the stable order of the ids (None: already sorted, as the rays of a scene are, view by view);
        #: 16-bit keys where they fit, which numpy sorts by radix (the same order: a stable sort is unique)
        self.order = None
        if len(view_ids) > 1 and not np.all(view_ids[1:] >= view_ids[:-1]):
            self.order = np.argsort(view_ids.astype(np.int16) if num_views <= 2 ** 15 else view_ids, kind='stable')
        counts = np.bincount(view_ids, minlength=num_views).astype(np.int64)
        self.starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.sizes = counts

    def __call__(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values = np.asarray(values)
        if values.shape != (self.n,):
            raise ValueError(f'values must be ({self.n},), got {values.shape}')
        med = np.empty(self.num_views)
        counts = np.empty(self.num_views, np.int64)
        ordered = values if self.order is None else values[self.order]
        _segment_medians(ordered.astype(np.float64), self.starts, self.sizes, med, counts)
        return med, counts


@njit(cache=True, parallel=True)
def _segment_medians(sorted_values, starts, sizes, med, counts):
    for i in prange(starts.shape[0]):
        seg = sorted_values[starts[i]:starts[i] + sizes[i]]
        vals = seg[np.isfinite(seg)]
        counts[i] = vals.shape[0]
        med[i] = np.median(vals) if vals.shape[0] else np.nan


def view_scales(offsets: np.ndarray, view_ids: np.ndarray | ViewMedians, num_views: int, *, min_rays: int = 200,
                max_dev: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Per-view depth factors ``1 + median(q)`` of the known offsets of each view's rays.

    Args:
        offsets: ``(N,)`` offsets of :func:`surface_offsets` (NaN = unknown).
        view_ids: ``(N,)`` int view of each ray, in ``[0, num_views)``, or a :class:`ViewMedians` of them.
        num_views: number of views.
        min_rays: views with fewer known offsets keep factor 1.
        max_dev: factors are clipped to ``[1 - max_dev, 1 + max_dev]``.

    Returns:
        ``(factors (V,) float64, rays used (V,) int64)``.
    """
    medians = view_ids if isinstance(view_ids, ViewMedians) else ViewMedians(view_ids, num_views)
    med, counts = medians(offsets)
    factors = np.where(counts >= max(int(min_rays), 1), 1.0 + np.nan_to_num(med), 1.0)
    return np.clip(factors, 1.0 - max_dev, 1.0 + max_dev), counts


@njit(cache=True, parallel=True, fastmath=False)
def _rescale_kernel(origins, view_ids, ends, idx, factors, out):
    for k in prange(idx.shape[0]):
        r = idx[k]
        v = view_ids[r]
        f = factors[v]
        for a in range(3):
            o = origins[v, a]
            out[k, a] = o + f * (ends[r, a] - o)


def rescaled_ends(origins: np.ndarray, view_ids: np.ndarray, ends: np.ndarray, idx: np.ndarray,
                  factors: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """End points ``ends[idx]`` moved along their rays by their view's depth factor, ``o + f (p - o)``.

    Args:
        origins: ``(V, 3) float32`` camera centres; view_ids: ``(N,)`` the view of each ray.
        ends: ``(N, 3) float32`` end points; idx: ``(K,)`` integer indices of the rays to move.
        factors: ``(V,) float32`` depth factor per view.
        out: optional ``(K, 3) float32`` C-contiguous array to write into.

    Returns:
        ``(K, 3) float32``, computed in float32 as numpy's ``o + f * (p - o)`` would, bit for bit.
    """
    for name, a, nd in (('origins', origins, 2), ('ends', ends, 2), ('factors', factors, 1)):
        if a.dtype != np.float32 or a.ndim != nd:
            raise ValueError(f'{name} must be {nd}-D float32, got {a.dtype} {a.shape}')
    if len(view_ids) != len(ends) or len(idx) and (idx.min() < 0 or idx.max() >= len(ends)):
        raise ValueError('view_ids must be (N,) like ends and idx must index them')
    if out is None:
        out = np.empty((len(idx), 3), np.float32)
    if out.shape != (len(idx), 3) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError(f'out must be a C-contiguous ({len(idx)}, 3) float32 array')
    _rescale_kernel(np.ascontiguousarray(origins), view_ids, ends, idx, factors, out)
    return out


@njit(cache=True, parallel=True, fastmath=False)
def _ranges_sides_kernel(origins, view_ids, ends, idx, x_axis, rng, side):
    for k in prange(idx.shape[0]):
        r = idx[k]
        v = view_ids[r]
        dx = ends[r, 0] - origins[v, 0]
        dy = ends[r, 1] - origins[v, 1]
        dz = ends[r, 2] - origins[v, 2]
        rng[k] = np.sqrt(dx * dx + dy * dy + dz * dz)
        side[k] = dx * x_axis[v, 0] + dy * x_axis[v, 1] + dz * x_axis[v, 2] > 0


def ray_ranges_and_sides(origins: np.ndarray, view_ids: np.ndarray, ends: np.ndarray, idx: np.ndarray,
                         x_axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per ray ``idx``: its length ``|p - o|`` and the image half of its pixel (right of the optical axis).

    Args:
        origins: ``(V, 3) float32`` camera centres; view_ids: ``(N,)`` the view of each ray.
        ends: ``(N, 3) float32`` end points; idx: ``(K,)`` integer indices of the rays.
        x_axis: ``(V, 3) float32`` each camera's x axis (image right) in the frame of the points.

    Returns:
        ``(ranges (K,) float32, right (K,) bool)``: ``ranges`` as numpy's ``np.linalg.norm(p - o, axis=1)`` in
        float32 computes it, bit for bit; ``right``: ``(p - o) . x_axis > 0`` in float32.
    """
    for name, a in (('origins', origins), ('ends', ends), ('x_axis', x_axis)):
        if a.dtype != np.float32 or a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f'{name} must be (*, 3) float32, got {a.dtype} {a.shape}')
    if x_axis.shape != origins.shape:
        raise ValueError(f'x_axis must be {origins.shape} like origins, got {x_axis.shape}')
    if len(view_ids) != len(ends) or len(idx) and (idx.min() < 0 or idx.max() >= len(ends)):
        raise ValueError('view_ids must be (N,) like ends and idx must index them')
    rng, side = np.empty(len(idx), np.float32), np.empty(len(idx), bool)
    _ranges_sides_kernel(np.ascontiguousarray(origins), view_ids, ends, idx, np.ascontiguousarray(x_axis), rng, side)
    return rng, side
