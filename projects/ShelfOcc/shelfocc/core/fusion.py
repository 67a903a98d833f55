"""Point-level building blocks of the label engine (steps 3 to 6): pixel filters, binning of
points into a (possibly rotated) voxel grid, and the confidence filter's keep rules.

Pure numpy/numba; frames follow :mod:`shelfocc.core.geometry`.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from shelfocc.core.classes import NUM_SEMANTIC
from shelfocc.core.geometry import invert_intrinsics, invert_rigid
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.subvoxel import subvoxel_masks  # noqa: F401  (a building block of the filter)


def depth_edge_mask(depth: np.ndarray, rel_threshold: float, side: str = 'both', radius: int = 1,
                    spikes: bool = False) -> np.ndarray:
    """Pixels at depth discontinuities (flying pixels).

    Args:
        depth: ``(H, W)`` z-depth; invalid pixels (<= 0 or non-finite) have no depth.
        rel_threshold: relative depth step that makes an edge.
        side: ``'both'``: a pixel is an edge when ``max |d - d_nb| / d`` over its neighbours exceeds
            the threshold, an invalid neighbour counting as a discontinuity (both sides of a jump go).
            ``'far'``: only when a neighbour lies nearer, ``(d - min d_nb) / d`` above the threshold;
            the occluding side of a jump is kept (its depth is the surface's, and the pixels that
            straddle the jump, mixed or bled onto the background, lie behind it), and so are pixels
            beside invalid ones (sky, no depth: farther than anything).
        radius: the neighbourhood is ``(2 radius + 1)^2`` pixels (Chebyshev radius; 1 = 8 neighbours).
        spikes: also mark isolated spikes, pixels nearer than every neighbour by more than the threshold
            (invalid neighbours count as farther): a continuous surface has none, a mixed pixel between
            two depths may.

    Returns:
        ``(H, W) bool``, True at edges.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f'depth must be (H, W), got {d.shape}')
    if side not in ('both', 'far'):
        raise ValueError(f"side must be 'both' or 'far', got {side!r}")
    if int(radius) < 1:
        raise ValueError(f'radius must be >= 1, got {radius}')
    import cv2
    valid = np.isfinite(d) & (d > 0)
    k = np.ones((2 * int(radius) + 1,) * 2, np.uint8)
    big = np.float32(3e38)
    nearest = cv2.erode(np.where(valid, d, big).astype(np.float32), k, borderType=cv2.BORDER_REPLICATE)
    with np.errstate(divide='ignore', invalid='ignore'):
        dv = np.where(valid, d, np.float32(1.0))
        rel = (dv - nearest) / dv                       # a nearer neighbour, relative
        if side == 'both':
            farthest = cv2.dilate(np.where(valid, d, 0).astype(np.float32), k, borderType=cv2.BORDER_REPLICATE)
            rel = np.maximum(rel, (farthest - dv) / dv)
            # an invalid pixel in the neighbourhood is a discontinuity
            holes = cv2.dilate((~valid).astype(np.uint8), k, borderType=cv2.BORDER_REPLICATE) > 0
            rel = np.where(holes, np.inf, rel)
    out = valid & (rel > rel_threshold)
    if spikes:
        ring = k.copy()
        ring[int(radius), int(radius)] = 0
        others = cv2.erode(np.where(valid, d, big).astype(np.float32), ring, borderType=cv2.BORDER_REPLICATE)
        with np.errstate(divide='ignore', invalid='ignore'):
            out |= valid & ((others - dv) / dv > rel_threshold)
    return out


def label_border_mask(sem: np.ndarray, class_lut: np.ndarray, radius: int) -> np.ndarray:
    """Pixels of the classes in ``class_lut`` within ``radius`` px (Chebyshev) of another label.

    Args:
        sem: ``(H, W) uint8`` class ids (255 = none).
        class_lut: ``(256,) bool`` classes to test.
        radius: 0 disables the test.

    Returns:
        ``(H, W) bool``, True for pixels to drop.
    """
    sem = np.asarray(sem)
    sel = class_lut[sem]
    if radius <= 0 or not sel.any():
        return np.zeros(sem.shape, dtype=bool)
    import cv2
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    s16 = sem.astype(np.uint8)
    lo = cv2.erode(s16, k, borderType=cv2.BORDER_REPLICATE)
    hi = cv2.dilate(s16, k, borderType=cv2.BORDER_REPLICATE)
    return sel & ((lo != s16) | (hi != s16))


def _labelled_points(points, labels, width=NUM_SEMANTIC):
    """Checked ``(N, 3) float32`` points and ``(N,) uint8`` class ids ``0 .. width - 1``, C-contiguous."""
    points = np.ascontiguousarray(points, dtype=np.float32)
    labels = np.ascontiguousarray(labels, dtype=np.uint8)
    if points.ndim != 2 or points.shape[1] != 3 or labels.shape != (points.shape[0],):
        raise ValueError(f'points (N, 3) and labels (N,) expected, got {points.shape}, {labels.shape}')
    if labels.size and labels.max() >= width:
        raise ValueError(f'labels must be class ids 0..{width - 1}')
    return points, labels


@nb.njit(cache=True)
def _bin_points(points, labels, rot, trans, lower, inv_vs, nx, ny, nz, hist, skip):
    n = points.shape[0]
    use_skip = skip.shape[0] == n
    for i in range(n):
        if use_skip and skip[i]:
            continue
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        gx = rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z + trans[0]
        gy = rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z + trans[1]
        gz = rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z + trans[2]
        ix = int(np.floor((gx - lower[0]) * inv_vs))
        iy = int(np.floor((gy - lower[1]) * inv_vs))
        iz = int(np.floor((gz - lower[2]) * inv_vs))
        if ix < 0 or iy < 0 or iz < 0 or ix >= nx or iy >= ny or iz >= nz:
            continue
        hist[(ix * ny + iy) * nz + iz, labels[i]] += 1


def bin_points(points: np.ndarray, labels: np.ndarray, src2grid: np.ndarray, grid: VoxelGrid,
               hist: np.ndarray | None = None, width: int = NUM_SEMANTIC, skip: np.ndarray | None = None) -> np.ndarray:
    """Add points to a per-voxel class histogram of ``grid``.

    Args:
        points: ``(N, 3) float32`` points in a source frame (e.g. global).
        labels: ``(N,) uint8`` class ids ``0 .. K - 1`` (Occ3D-nuScenes: 0..16).
        src2grid: ``(4, 4)`` transform from the source frame to the grid's frame (e.g. global2ego).
        grid: the target grid; points outside it are ignored.
        hist: optional ``(V, K) int32`` histogram to add to (in place).
        width: ``K`` of a new histogram (:attr:`~shelfocc.core.classes.ClassSet.hist_width`).
        skip: optional ``(N,) bool``: the points to leave out (as ``points[~skip]`` would, without the copy).

    Returns:
        ``(V, K) int32`` histogram, ``V = grid.num_voxels`` in C order of ``grid.shape``.
    """
    if hist is None:
        hist = np.zeros((grid.num_voxels, width), dtype=np.int32)
    points, labels = _labelled_points(points, labels, hist.shape[1])
    if skip is None:
        skip = np.zeros(0, np.bool_)
    else:
        skip = np.ascontiguousarray(skip, dtype=np.bool_)
        if skip.shape != (len(points),):
            raise ValueError(f'skip must be ({len(points)},) bool, got {skip.shape}')
    m = np.asarray(src2grid, dtype=np.float64)
    nx, ny, nz = grid.shape
    _bin_points(points, labels, np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]),
                grid.lower, 1.0 / grid.voxel_size, nx, ny, nz, hist, skip)
    return hist


@nb.njit(cache=True)
def _tile_sort(points, labels, tile):
    n = points.shape[0]
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        lo_x = min(lo_x, points[i, 0])
        hi_x = max(hi_x, points[i, 0])
        lo_y = min(lo_y, points[i, 1])
        hi_y = max(hi_y, points[i, 1])
    if n == 0:
        lo_x = lo_y = hi_x = hi_y = 0.0
    ntx = int(np.floor((hi_x - lo_x) / tile)) + 1
    nty = int(np.floor((hi_y - lo_y) / tile)) + 1
    keys = np.empty(n, dtype=np.int64)
    start = np.zeros(ntx * nty + 1, dtype=np.int64)
    for i in range(n):
        tx = min(max(int((points[i, 0] - lo_x) / tile), 0), ntx - 1)
        ty = min(max(int((points[i, 1] - lo_y) / tile), 0), nty - 1)
        k = tx * nty + ty
        keys[i] = k
        start[k + 1] += 1
    for k in range(ntx * nty):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    out_p = np.empty_like(points)
    out_l = np.empty_like(labels)
    for i in range(n):
        j = fill[keys[i]]
        fill[keys[i]] += 1
        out_p[j, 0] = points[i, 0]
        out_p[j, 1] = points[i, 1]
        out_p[j, 2] = points[i, 2]
        out_l[j] = labels[i]
    return out_p, out_l, start, np.array([lo_x, lo_y]), ntx, nty


class TiledPoints:
    """Points sorted into square x-y tiles of the source frame, for frame-by-frame re-binning.

    Sorting makes the histogram writes of :func:`bin_points_batch` nearly sequential, and the tiles
    let each frame visit only the points whose tiles overlap its grid.

    Args:
        points: ``(N, 3) float32`` in the source frame (e.g. global); labels ``(N,) uint8``.
        tile: tile edge in metres.
    """

    def __init__(self, points: np.ndarray, labels: np.ndarray, tile: float = 3.2):
        points, labels = _labelled_points(points, labels, 255)  # the histogram width is checked at binning
        self.tile = float(tile)
        self.points, self.labels, self.start, self.lo, self.ntx, self.nty = _tile_sort(points, labels, self.tile)

    def __len__(self):
        return len(self.points)


@nb.njit(cache=True, parallel=True)
def _bin_tiled_batch(points, labels, start, lo, tile, ntx, nty, rots, transs, corners, lower, inv_vs,
                     nx, ny, nz, hist):
    keep_all = np.zeros(0, np.bool_)  # _bin_points' skip: none
    for f in nb.prange(rots.shape[0]):
        # source-frame x-y bounds of this frame's grid box -> tile range
        x0 = corners[f, :, 0].min()
        x1 = corners[f, :, 0].max()
        y0 = corners[f, :, 1].min()
        y1 = corners[f, :, 1].max()
        tx0 = max(int(np.floor((x0 - lo[0]) / tile)), 0)
        tx1 = min(int(np.floor((x1 - lo[0]) / tile)), ntx - 1)
        ty0 = max(int(np.floor((y0 - lo[1]) / tile)), 0)
        ty1 = min(int(np.floor((y1 - lo[1]) / tile)), nty - 1)
        if tx0 > tx1 or ty0 > ty1:
            continue
        for tx in range(tx0, tx1 + 1):
            a = start[tx * nty + ty0]
            b = start[tx * nty + ty1 + 1]
            _bin_points(points[a:b], labels[a:b], rots[f], transs[f], lower, inv_vs, nx, ny, nz, hist[f], keep_all)


def bin_points_batch(tiled: TiledPoints, src2grids: np.ndarray, grid: VoxelGrid,
                     width: int = NUM_SEMANTIC, out: np.ndarray | None = None) -> np.ndarray:
    """:func:`bin_points` of one point set into several frames' grids at once, a thread a frame.

    Exact: every point is transformed into every frame whose grid box its tile overlaps.

    Args:
        tiled: the points, see :class:`TiledPoints`.
        src2grids: ``(F, 4, 4)`` source-to-grid transforms, one per frame.

        width: ``K``, histogram columns (17 for Occ3D-nuScenes); the labels must lie below it.
        out: optional C-contiguous ``(F', V, K) int32`` buffer, ``F' >= F``, whose first ``F`` histograms are
            zeroed and filled (a buffer kept over a scene's batches: a new array of that size costs its page
            faults again each time, several times the zeroing).

    Returns:
        ``(F, V, K) int32`` histograms (``F * V * 4K`` bytes: batch frames by the thread count; ``out[:F]``
        where given).
    """
    m = np.asarray(src2grids, dtype=np.float64).reshape(-1, 4, 4)
    if len(tiled) and int(tiled.labels.max()) >= width:
        raise ValueError(f'labels must be class ids 0..{width - 1}')
    if out is None:
        hist = np.zeros((len(m), grid.num_voxels, width), dtype=np.int32)
    else:
        if (out.dtype != np.int32 or out.ndim != 3 or out.shape[0] < len(m) or out.shape[1:] != (grid.num_voxels, width)
                or not out.flags.c_contiguous):
            raise ValueError(f'out must be a C-contiguous (>= {len(m)}, {grid.num_voxels}, {width}) int32 array, '
                             f'got {out.shape} {out.dtype}')
        hist = out[:len(m)]
        hist.fill(0)
    if len(tiled) == 0:
        return hist
    lo, hi = grid.lower, grid.upper
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    inv = np.stack([invert_rigid(a) for a in m])
    corners = np.einsum('fij,kj->fki', inv[:, :3, :3], box) + inv[:, None, :3, 3]
    nx, ny, nz = grid.shape
    _bin_tiled_batch(tiled.points, tiled.labels, tiled.start, tiled.lo, tiled.tile, tiled.ntx, tiled.nty,
                     np.ascontiguousarray(m[:, :3, :3]), np.ascontiguousarray(m[:, :3, 3]),
                     np.ascontiguousarray(corners), grid.lower, 1.0 / grid.voxel_size, nx, ny, nz, hist)
    return hist


@nb.njit(cache=True, parallel=True)
def _flat_index(points, lower, inv_vs, nx, ny, nz, out):
    for i in nb.prange(points.shape[0]):
        ix = int(np.floor((points[i, 0] - lower[0]) * inv_vs))
        iy = int(np.floor((points[i, 1] - lower[1]) * inv_vs))
        iz = int(np.floor((points[i, 2] - lower[2]) * inv_vs))
        if ix < 0 or iy < 0 or iz < 0 or ix >= nx or iy >= ny or iz >= nz:
            out[i] = -1
        else:
            out[i] = (ix * ny + iy) * nz + iz


def flat_voxel_index(points: np.ndarray, grid: VoxelGrid, out: np.ndarray | None = None) -> np.ndarray:
    """``(N,) int64`` C-order flat voxel index of ``(N, 3)`` points in ``grid``'s frame, -1 outside.

    Same rule as :meth:`VoxelGrid.points_to_indices` (half-open voxels), in one pass. ``out``: an ``(N,)``
    int64 or int32 array to write into instead (int32 only for grids of fewer than 2**31 voxels).
    """
    points = np.ascontiguousarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must be (N, 3), got {points.shape}')
    if out is None:
        out = np.empty(len(points), dtype=np.int64)
    elif out.shape != (len(points),) or out.dtype not in (np.int32, np.int64) or (
            out.dtype == np.int32 and grid.num_voxels >= 2**31):
        raise ValueError(f'out must be ({len(points)},) int64, or int32 below 2**31 voxels; '
                         f'got {out.shape} {out.dtype}')
    nx, ny, nz = grid.shape
    _flat_index(points, grid.lower, 1.0 / grid.voxel_size, nx, ny, nz, out)
    return out


@nb.njit(cache=True)
def _confirmed_points(flat, labels, passes, hits, ratio, floor, keep):
    count = np.zeros(passes.shape[0], dtype=np.int32)
    for i in range(flat.shape[0]):
        f = flat[i]
        if f < 0:
            continue
        h = hits[f]
        if h > 0 and passes[f] <= ratio[labels[i]] * h:
            keep[i] = True
            count[f] += 1
    for i in range(flat.shape[0]):
        if keep[i] and count[flat[i]] < floor[labels[i]]:
            keep[i] = False


def confirmed_points(flat: np.ndarray, labels: np.ndarray, passes: np.ndarray, hits: np.ndarray,
                     pass_ratio: np.ndarray, min_points: int | np.ndarray) -> np.ndarray:
    """The confidence filter's keep rule, per point.

    A point is kept when its voxel was hit (``hits > 0``) and passed no more than
    ``pass_ratio[label] * hits`` times, and its voxel holds at least ``min_points`` kept points (of any class).

    Args:
        flat: ``(N,) int64`` (or int32) flat voxel index of each point, -1 outside the grid (dropped).
        labels: ``(N,) uint8`` class ids; passes, hits: per-voxel counts (any shape, C order).
        pass_ratio: ``(K,)`` per-class ratio (K > every label).
        min_points: pruning threshold: an int, or ``(K,)`` ints, the threshold of a point by its class.

    Returns:
        ``(N,) bool``.
    """
    keep = np.zeros(len(flat), dtype=bool)
    ratio = np.ascontiguousarray(pass_ratio, dtype=np.float64)
    floor = np.asarray(min_points, dtype=np.int64)
    if floor.ndim and floor.shape != ratio.shape:
        raise ValueError(f'min_points: need one floor per class like pass_ratio {ratio.shape}, got {floor.shape}')
    floor = np.ascontiguousarray(np.broadcast_to(floor, ratio.shape))
    flat = np.ascontiguousarray(flat, dtype=flat.dtype if flat.dtype in (np.int32, np.int64) else np.int64)
    _confirmed_points(flat, np.ascontiguousarray(labels, dtype=np.uint8),
                      np.ascontiguousarray(passes, dtype=np.int32).reshape(-1),
                      np.ascontiguousarray(hits, dtype=np.int32).reshape(-1), ratio, floor, keep)
    return keep


def confirmed_voxels(passes: np.ndarray, hits: np.ndarray, pass_ratio: float = 1.0) -> np.ndarray:
    """Voxels whose evidence confirms them: ``hits > 0`` and ``passes <= pass_ratio * hits``."""
    passes = np.asarray(passes)
    hits = np.asarray(hits)
    return (hits > 0) & (passes <= pass_ratio * hits)


def dense_voxel_mask(flat_idx: np.ndarray, num_voxels: int, min_points: int) -> np.ndarray:
    """``(num_voxels,) bool``: voxels holding at least ``min_points`` of the given points."""
    if min_points <= 1:
        out = np.zeros(num_voxels, dtype=bool)
        out[flat_idx] = True
        return out
    return np.bincount(flat_idx, minlength=num_voxels) >= min_points


@nb.njit(cache=True, parallel=True)
def _grazing_band(d, k_inv, thickness, max_rel, out):
    """``out[q]``: the band of ``(thickness[q], max_rel[q])`` per pixel (see :func:`grazing_bands`). Each pixel is
    unprojected once (``pts``; ``ok`` whether its depth is valid), then its normal taken from its four neighbours."""
    h, w = d.shape
    pts = np.empty((h, w, 3))
    ok = np.empty((h, w), np.bool_)
    for r in nb.prange(h):
        v = r + 0.5
        for c in range(w):
            z = d[r, c]
            ok[r, c] = z > 0.0 and np.isfinite(z)
            u = c + 0.5
            for a in range(3):
                pts[r, c, a] = (k_inv[a, 0] * u + k_inv[a, 1] * v + k_inv[a, 2]) * z
    for r in nb.prange(1, h - 1):
        for c in range(1, w - 1):
            if not (ok[r, c] and ok[r, c + 1] and ok[r, c - 1] and ok[r + 1, c] and ok[r - 1, c]):
                continue
            cx, cy, cz = pts[r, c, 0], pts[r, c, 1], pts[r, c, 2]
            rng = np.sqrt(cx * cx + cy * cy + cz * cz)
            ux = pts[r, c + 1, 0] - pts[r, c - 1, 0]
            uy = pts[r, c + 1, 1] - pts[r, c - 1, 1]
            uz = pts[r, c + 1, 2] - pts[r, c - 1, 2]
            vx = pts[r + 1, c, 0] - pts[r - 1, c, 0]
            vy = pts[r + 1, c, 1] - pts[r - 1, c, 1]
            vz = pts[r + 1, c, 2] - pts[r - 1, c, 2]
            lim = (0.25 * rng) ** 2
            if ux * ux + uy * uy + uz * uz >= lim or vx * vx + vy * vy + vz * vz >= lim:
                continue  # neighbours not continuous: no reliable normal
            nx = uy * vz - uz * vy
            ny = uz * vx - ux * vz
            nz = ux * vy - uy * vx
            nn = np.sqrt(nx * nx + ny * ny + nz * nz)
            if nn == 0.0 or rng == 0.0:
                continue
            cos = abs(nx * cx + ny * cy + nz * cz) / (nn * rng)
            for q in range(thickness.shape[0]):
                b = max_rel[q] * rng
                if cos > 0.0 and thickness[q] / cos < b:
                    b = thickness[q] / cos
                out[q, r, c] = b


def grazing_bands(depth: np.ndarray, cam2img: np.ndarray, params: list[tuple[float, float]]) -> np.ndarray:
    """:func:`grazing_band` for several ``(thickness, max_rel)`` pairs at once (the normals are computed once).

    Args:
        depth: ``(H, W)`` z-depth (<= 0 or non-finite invalid).
        cam2img: ``(3, 3)`` intrinsics at the map's resolution.
        params: ``Q`` pairs ``(thickness, max_rel)``.

    Returns:
        ``(Q, H, W) float32`` bands in metres, ``out[q]`` the same as ``grazing_band(depth, cam2img, *params[q])``.
    """
    d = np.ascontiguousarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f'depth must be (H, W), got {d.shape}')
    thickness = np.array([float(t) for t, _ in params], dtype=np.float64)
    max_rel = np.array([float(m) for _, m in params], dtype=np.float64)
    out = np.zeros((len(thickness),) + d.shape, dtype=np.float32)
    if len(thickness) == 0:
        return out
    _grazing_band(d, invert_intrinsics(cam2img), thickness, max_rel, out)
    return out


def grazing_band(depth: np.ndarray, cam2img: np.ndarray, thickness: float, max_rel: float) -> np.ndarray:
    """Per-pixel extra tolerance band (m) from the local surface orientation.

    A ray meeting a surface at angle ``theta`` to its normal travels ``thickness / cos(theta)``
    inside the slab of that thickness around the surface before it ends: the voxels it crosses there
    hold the surface itself (road under a grazing ray). Normals come from central differences of
    the unprojected depth map; pixels without valid, continuous neighbours (each neighbour closer
    than a quarter of the range) and border pixels get 0.

    Args:
        depth: ``(H, W)`` z-depth (<= 0 or non-finite invalid).
        cam2img: ``(3, 3)`` intrinsics at the map's resolution.
        thickness: slab thickness (m), e.g. one voxel.
        max_rel: cap, as a fraction of the pixel's range.

    Returns:
        ``(H, W) float32`` band in metres, ``<= max_rel * range``.
    """
    return grazing_bands(depth, cam2img, [(thickness, max_rel)])[0]
