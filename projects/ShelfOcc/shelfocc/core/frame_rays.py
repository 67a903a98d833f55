"""A frame's own rays as evidence on its dynamic points (the single-frame cleaning of step 5).

The label engine re-introduces dynamic-class points per frame. The frame's rays (all its cameras, so
overlapping cameras check each other) test them: a voxel that the rays pass through more than
``pass_ratio`` times as often as they end in is free at that time, and its dynamic points (flying
pixels in front of and behind objects) go. With sub-voxel masks of the tested points
(:func:`shelfocc.core.subvoxel.subvoxel_masks`) a ray passes a voxel only where it crosses a sub-cell the
points fill, so a ray that skims an object's border voxel is no evidence against the object.

Only the counts in the voxels of the tested points decide, so with the cameras given, the rays that cannot
meet one of those voxels are left out before the walk (:func:`rays_near_voxels`: a ray meets a voxel in front
of its camera only through a pixel inside the voxel's projected corners). The decisions are the same.

Pure numpy / numba, no file I/O; the label engine's adapter is ``SceneLabeler.dynamic_points``.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from shelfocc.core.fusion import confirmed_voxels
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast import count_ray_traversals
from shelfocc.core.subvoxel import subvoxel_masks

#: pixels added on every side of a voxel's projected corners (rounding of the projections)
_MARGIN_PX = 1
#: m: the voxels are cut at this depth in front of each camera before their projection; the part nearer the
#: camera plane is reached by the rays through the image only within a few times this of the camera centre
_NEAR_Z = 0.05
#: the 12 edges of a voxel, as pairs of its corners (corner ``(i, j, k)`` is ``4 i + 2 j + k``)
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count('1') == 1], np.int64)


@nb.njit(cache=True)
def _footprint_masks(u0, u1, v0, v1, cam, whole, hws, offsets, out):
    """Rasterize per camera the pixel rectangles ``[u0, u1] x [v0, v1]`` (inclusive, clipped) of the voxels into
    ``out`` (the cameras' masks, flat, camera ``c`` from ``offsets[c]``); a camera with ``whole[c]`` is all set."""
    for c in range(hws.shape[0]):
        if whole[c]:
            out[offsets[c]:offsets[c + 1]] = True
    for k in range(u0.shape[0]):
        c = cam[k]
        if whole[c]:
            continue
        h, w = hws[c, 0], hws[c, 1]
        a, b = max(u0[k], 0), min(u1[k], w - 1)
        lo, hi = max(v0[k], 0), min(v1[k], h - 1)
        for v in range(lo, hi + 1):
            base = offsets[c] + v * w
            for u in range(a, b + 1):
                out[base + u] = True


def _cat(parts: list) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


@nb.njit(cache=True)
def _voxel_rects(lo, vs, g2c, k, reach_sq, edges, margin, near_z):
    """Per voxel (lower corners ``lo (M, 3)``, edge ``vs``) its pixel rectangle ``(u0, u1, v0, v1)`` in one
    camera (``g2c (4, 4)``, ``k (3, 3)``; see :func:`rays_near_voxels`), ``u0 > u1`` for a voxel behind the cut;
    and whether a voxel lies within ``sqrt(reach_sq)`` of the camera centre (then the camera keeps all rays)."""
    m = lo.shape[0]
    rect = np.empty((m, 4), np.int64)
    cx = -(g2c[0, 0] * g2c[0, 3] + g2c[1, 0] * g2c[1, 3] + g2c[2, 0] * g2c[2, 3])
    cy = -(g2c[0, 1] * g2c[0, 3] + g2c[1, 1] * g2c[1, 3] + g2c[2, 1] * g2c[2, 3])
    cz = -(g2c[0, 2] * g2c[0, 3] + g2c[1, 2] * g2c[1, 3] + g2c[2, 2] * g2c[2, 3])
    q = np.empty((8, 3))
    for i in range(m):
        d2 = 0.0
        for a, c in ((0, cx), (1, cy), (2, cz)):
            g = max(lo[i, a] - c, c - lo[i, a] - vs, 0.0)
            d2 += g * g
        if d2 <= reach_sq:
            return rect, True
        for n in range(8):
            x = lo[i, 0] + vs * (n >> 2)
            y = lo[i, 1] + vs * ((n >> 1) & 1)
            z = lo[i, 2] + vs * (n & 1)
            for r in range(3):
                q[n, r] = g2c[r, 0] * x + g2c[r, 1] * y + g2c[r, 2] * z + g2c[r, 3]
        u_lo, u_hi, v_lo, v_hi = 1e18, -1e18, 1e18, -1e18
        seen = False
        for n in range(20):
            if n < 8:
                px, py, pz = q[n, 0], q[n, 1], q[n, 2]
                if pz < near_z:
                    continue
            else:
                a, b = edges[n - 8, 0], edges[n - 8, 1]
                za, zb = q[a, 2], q[b, 2]
                if not ((za - near_z) * (zb - near_z) < 0):
                    continue
                t = (near_z - za) / (zb - za)
                px = q[a, 0] + t * (q[b, 0] - q[a, 0])
                py = q[a, 1] + t * (q[b, 1] - q[a, 1])
                pz = near_z
            w = k[2, 0] * px + k[2, 1] * py + k[2, 2] * pz
            u = (k[0, 0] * px + k[0, 1] * py + k[0, 2] * pz) / w
            v = (k[1, 0] * px + k[1, 1] * py + k[1, 2] * pz) / w
            u_lo, u_hi, v_lo, v_hi = min(u_lo, u), max(u_hi, u), min(v_lo, v), max(v_hi, v)
            seen = True
        if seen:
            rect[i, 0] = np.int64(np.floor(max(u_lo, -1e9))) - margin
            rect[i, 1] = np.int64(np.floor(min(u_hi, 1e9))) + margin
            rect[i, 2] = np.int64(np.floor(max(v_lo, -1e9))) - margin
            rect[i, 3] = np.int64(np.floor(min(v_hi, 1e9))) + margin
        else:
            rect[i, 0], rect[i, 1], rect[i, 2], rect[i, 3] = 1, 0, 1, 0
    return rect, False


@nb.njit(cache=True)
def _rays_in_masks(ids, ends, g2c, k, hws, offsets, masks, out):
    """``out[r]``: ray ``r``'s end projects (in its camera ``ids[r]``) onto a set pixel of ``masks``, or outside
    its image (walked, the safe side)."""
    for r in range(ids.shape[0]):
        c = ids[r]
        x, y, z = np.float64(ends[r, 0]), np.float64(ends[r, 1]), np.float64(ends[r, 2])
        p0 = g2c[c, 0, 0] * x + g2c[c, 0, 1] * y + g2c[c, 0, 2] * z + g2c[c, 0, 3]
        p1 = g2c[c, 1, 0] * x + g2c[c, 1, 1] * y + g2c[c, 1, 2] * z + g2c[c, 1, 3]
        p2 = g2c[c, 2, 0] * x + g2c[c, 2, 1] * y + g2c[c, 2, 2] * z + g2c[c, 2, 3]
        w = k[c, 2, 0] * p0 + k[c, 2, 1] * p1 + k[c, 2, 2] * p2
        if not w > 0.0:
            out[r] = True
            continue
        u = np.floor((k[c, 0, 0] * p0 + k[c, 0, 1] * p1 + k[c, 0, 2] * p2) / w)
        v = np.floor((k[c, 1, 0] * p0 + k[c, 1, 1] * p1 + k[c, 1, 2] * p2) / w)
        h, wd = hws[c, 0], hws[c, 1]
        if not (u >= 0 and u < wd and v >= 0 and v < h):
            out[r] = True
            continue
        out[r] = masks[offsets[c] + np.int64(v) * wd + np.int64(u)]


def rays_near_voxels(voxels: np.ndarray, grid: VoxelGrid, cams: list, origin_ids: np.ndarray,
                     ends: np.ndarray) -> np.ndarray:
    """``(R,) bool``: the rays that may meet one of ``voxels`` (a superset of those that do).

    Args:
        voxels: ``(M,) int64`` flat indices into ``grid``.
        grid: the grid of the voxels and the rays.
        cams: per origin ``(grid2cam (4, 4), cam2img (3, 3), (H, W))``: the camera each ray of that origin
            leaves (OpenCV axes: z forward), its intrinsics and image size.
        origin_ids: ``(R,) int`` the origin of each ray.
        ends: ``(R, 3)`` the rays' end points in ``grid``'s frame (in front of their camera).

    A ray of camera ``c`` leaves through one pixel and stays in front of the camera. Where it meets a voxel
    at a depth of at least ``_NEAR_Z``, that pixel lies in the rectangle of the projections of the voxel's part
    at that depth or more (a convex body in front of a pinhole projects into the convex hull of its
    vertices' projections: the corners there and the edges' crossings of the cut), widened by ``_MARGIN_PX``.
    Nearer the camera plane, a ray through the image is within ``_NEAR_Z`` times its widest pixel direction of
    the camera centre: a camera with a voxel that near keeps all its rays. A voxel wholly nearer than the cut
    (behind the camera) meets none of them.
    """
    voxels = np.asarray(voxels, np.int64)
    n_cam = len(cams)
    hws = np.array([[int(h), int(w)] for _, _, (h, w) in cams], np.int64).reshape(-1, 2)
    offsets = np.concatenate([[0], np.cumsum(hws[:, 0] * hws[:, 1])]).astype(np.int64)
    g2c = np.stack([np.asarray(c[0], np.float64) for c in cams]).reshape(-1, 4, 4)
    ks = np.stack([np.asarray(c[1], np.float64) for c in cams]).reshape(-1, 3, 3)
    lo = grid.lower + np.stack(np.unravel_index(voxels, grid.shape), axis=1) * grid.voxel_size
    rects, cam = [], []
    whole = np.zeros(n_cam, bool)
    for c in range(n_cam):
        h, w = hws[c]
        px = np.array([[-_MARGIN_PX, -_MARGIN_PX, 1], [w + _MARGIN_PX, -_MARGIN_PX, 1],
                       [-_MARGIN_PX, h + _MARGIN_PX, 1], [w + _MARGIN_PX, h + _MARGIN_PX, 1]], np.float64)
        reach = 2.0 * _NEAR_Z * np.linalg.norm(px @ np.linalg.inv(ks[c]).T, axis=1).max()  # m, with a factor 2
        rect, whole[c] = _voxel_rects(lo, float(grid.voxel_size), g2c[c], ks[c], reach * reach, _EDGES,
                                      _MARGIN_PX, _NEAR_Z)
        if not whole[c]:
            rects.append(rect)
            cam.append(np.full(len(rect), c, np.int64))
    rect = np.concatenate(rects) if rects else np.zeros((0, 4), np.int64)
    masks = np.zeros(int(offsets[-1]), bool)
    _footprint_masks(rect[:, 0], rect[:, 1], rect[:, 2], rect[:, 3], _cat(cam), whole, hws, offsets, masks)
    near = np.zeros(len(origin_ids), bool)
    _rays_in_masks(np.ascontiguousarray(origin_ids, np.int64), np.ascontiguousarray(ends, np.float32), g2c, ks,
                   hws, offsets, masks, near)
    return near


def frame_ray_keep(points: np.ndarray, flat: np.ndarray, origins: np.ndarray, origin_ids: np.ndarray,
                   ends: np.ndarray, grid: VoxelGrid, *, end_is_hit: np.ndarray | None = None,
                   ray_band: np.ndarray | None = None, band_abs: float = 0.0, band_rel: float = 0.0,
                   pass_ratio: float = 1.0, sub_div: int = 0, sub_dilate: int = 0,
                   cams: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Which of a frame's dynamic points its own rays leave standing.

    Args:
        points: ``(N, 3) float32`` the frame's dynamic points in ``grid``'s frame.
        flat: ``(N,) int64`` their flat voxel index in ``grid`` (-1: outside, never kept).
        origins, origin_ids, ends, end_is_hit, ray_band, band_abs, band_rel: the frame's rays in ``grid``'s
            frame, as :func:`~shelfocc.core.raycast.count_ray_traversals` takes them.
        grid: the frame's label grid.
        pass_ratio: a voxel is confirmed when ``hits > 0`` and ``passes <= pass_ratio * hits``.
        sub_div: sub-cells per voxel edge of the sub-voxel test on ``points`` (0: the voxel-level count).
        sub_dilate: sub-cells of dilation of the masks.
        cams: optional, per origin ``(grid2cam, cam2img, (H, W))`` (:func:`rays_near_voxels`): only the rays
            that may meet a voxel of ``points`` are walked; the same ``keep``.

    Returns:
        ``(keep (N,) bool, observed (X, Y, Z) bool)``: a point is kept inside the grid where its voxel is
        confirmed or no ray passes or ends there (no evidence either way); ``observed``: the voxels a ray
        passed or ended in (None with ``cams``: not every ray was walked).
    """
    points = np.asarray(points, np.float32)
    flat = np.asarray(flat, np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or flat.shape != (len(points),):
        raise ValueError(f'points must be (N, 3) with flat (N,), got {points.shape} and {flat.shape}')
    if cams is not None:
        if len(cams) != len(origins):
            raise ValueError(f'cams: need one per origin ({len(origins)}), got {len(cams)}')
        near = rays_near_voxels(np.unique(flat[flat >= 0]), grid, cams, origin_ids, ends)
        origin_ids, ends = np.asarray(origin_ids)[near], np.asarray(ends)[near]
        end_is_hit = None if end_is_hit is None else np.asarray(end_is_hit)[near]
        ray_band = None if ray_band is None else np.asarray(ray_band)[near]
    sub = subvoxel_masks(points, grid, sub_div, sub_dilate) if sub_div else None
    # the rays left near the points are few: one thread, without the per-thread count buffers and their merge
    passes, hits = count_ray_traversals(origins, origin_ids, ends, grid, end_is_hit=end_is_hit, band_abs=band_abs,
                                        band_rel=band_rel, ray_band=ray_band, sub_mask=sub, sub_div=sub_div or 4,
                                        num_threads=1 if cams is not None else None)
    inside = flat >= 0
    p, h = passes.reshape(-1)[flat[inside]], hits.reshape(-1)[flat[inside]]
    keep = np.zeros(len(flat), bool)
    keep[inside] = confirmed_voxels(p, h, pass_ratio) | ((h == 0) & (p == 0))
    return keep, (None if cams is not None else (passes > 0) | (hits > 0))
