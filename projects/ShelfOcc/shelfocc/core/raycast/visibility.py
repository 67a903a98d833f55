"""Camera visibility of every voxel of a label grid (the Occ3D ``mask_camera`` rule).

Each voxel-to-camera segment is walked backwards from the voxel (:func:`_segment_blocked`), so
occluded voxels stop at their occluder after a few steps. A walk is skipped or cut short where its
answer is certain (:mod:`shelfocc.core.raycast.shortcuts`): the segment runs deep through an occluder
already met (the same voxel's earlier walks, or a per-camera cache of occluders by image bin), or the
walk has entered a voxel from which every segment to the camera is free, or the voxel is one from
which every segment to the camera is blocked (the camera's cone classes, one pass over the grid per
camera): a visible voxel's walk mostly ends after a step or two instead of crossing the whole free
stretch to the camera, and the voxels under a road hidden from it need no walk. Same answers as
walking every segment.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from shelfocc.core.geometry import check_intrinsics, check_rigid
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.checks import _check_occupancy
from shelfocc.core.raycast.shortcuts import (
    COLUMN_BITS,
    CONE_FREE,
    CONE_HIDDEN,
    _cone_classes,
    _cone_columns,
    _pack_columns,
    _passes_deep,
)
from shelfocc.core.raycast.threads import _numba_threads, _resolve_threads
from shelfocc.core.raycast.walk import _INF, _exit_voxel, _flat_start, _setup, _step, _walk_start

_OCC_MAP_BINS = 256  # max image bins per side of the occluder cache


@njit(cache=True)
def _segment_blocked(occ_flat, px, py, pz, i, j, k, ox, oy, oz, cam_inside, cx_, cy_, cz_, cone, cam, lower, vs,
                     nx, ny, nz):
    """Whether the segment from the camera ``o`` to the point ``p`` inside voxel ``(i, j, k)``
    meets an occupied voxel (``occ_flat``: the occupancy in C order) strictly between the start
    voxel (the camera's own voxel ``(cx_, cy_, cz_)`` when ``cam_inside``, else the voxel where the
    segment enters the grid, which counts) and the target voxel.

    The walk goes backwards, from the target towards the camera: the voxels crossed are the same,
    and occluded voxels (under the ground, inside or behind objects) meet their occluder after a
    few steps instead of after the whole free stretch in front of the camera.

    ``cone[cam] (X * Y * Z,) uint8`` (C order): :func:`~shelfocc.core.raycast.shortcuts._cone_classes`
    of the camera (all 0 for a camera outside the grid): once the walk is in a voxel from whose every
    point every segment to the camera's voxel crosses free voxels only (or starts in one), the segment
    is not blocked.

    Returns ``(blocked, wx, wy, wz)``: the occupied voxel met first (from the target) when blocked
    (``-1`` each when not).
    """
    if cone[cam, np.uint64((i * ny + j) * nz + k)] == CONE_FREE:
        return False, np.int64(-1), np.int64(-1), np.int64(-1)
    dx = ox - px
    dy = oy - py
    dz = oz - pz
    if cam_inside:
        jx, jy, jz = cx_, cy_, cz_
    else:  # walk up to the voxel where the segment (seen from the target) leaves the grid
        _, _, _, _, s_exit = _setup(px, py, pz, dx, dy, dz, 1.0, lower, vs, nx, ny, nz)
        jx, jy, jz = _exit_voxel(px, py, pz, dx, dy, dz, s_exit, lower, vs, nx, ny, nz)
    ix, iy, iz = np.int64(i), np.int64(j), np.int64(k)
    stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
        px, py, pz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
    n = rx + ry + rz
    last = n - 1 if cam_inside else n  # the camera's own voxel is not checked
    f, mx, my, mz = _flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
    for _ in range(last):
        _ok, f, tx, ty, tz, rx, ry, rz = _step(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, _INF)
        if occ_flat[np.uint64(f)]:
            wx = f // (ny * nz)
            wy = (f - wx * (ny * nz)) // nz
            return True, wx, wy, f - (wx * ny + wy) * nz
        if cone[cam, np.uint64(f)] == CONE_FREE:
            return False, np.int64(-1), np.int64(-1), np.int64(-1)
    return False, np.int64(-1), np.int64(-1), np.int64(-1)


@njit(cache=True, parallel=True)
def _cone_kernel(occ, occ_bits, cam_vox, cam_in, out):
    """``out[c]``: :func:`~shelfocc.core.raycast.shortcuts._cone_classes` of each camera inside the grid, a
    thread a camera; with ``occ_bits`` (the packed columns of a grid of at most 64 layers, else ``(0, 0)``)
    by :func:`~shelfocc.core.raycast.shortcuts._cone_columns`, ~3x faster."""
    nx, ny, nz = occ.shape
    columns = occ_bits.shape[0] > 0
    for c in prange(out.shape[0]):
        if cam_in[c]:
            if columns:
                _cone_columns(occ_bits, nz, cam_vox[c, 0], cam_vox[c, 1], cam_vox[c, 2],
                              np.zeros((nx, ny), np.uint64), np.zeros((nx, ny), np.uint64), out[c])
            else:
                _cone_classes(occ, cam_vox[c, 0], cam_vox[c, 1], cam_vox[c, 2], out[c])


@njit(cache=True, parallel=True, fastmath=False)
def _visibility_kernel(occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw, max_range,
                       cone, occ_map, bin_scale, out):
    for i in prange(occ.shape[0]):
        _visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                          max_range, cone, occ_map, bin_scale, out)


@njit(cache=True, fastmath=False)
def _visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                      max_range, cone, occ_map, bin_scale, out):
    """Visibility of the voxels ``out[i]`` (one x slice). ``occ_map (T, C, Hb, Wb, 3) int32``: per
    thread slot and camera, the last occluder found for a target seen in each image bin of
    ``1 / bin_scale`` pixels (-1: none); a thread may read a slot another writes: every use is
    checked (:func:`_voxel_seen`), so any value gives the same answer."""
    nx, ny, nz = occ.shape
    occ_flat = occ.reshape(-1)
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
            fv = np.uint64((i * ny + j) * nz + k)
            for c in range(n_cams):
                if cone[c, fv] == CONE_HIDDEN:  # every segment from the voxel to this camera is blocked
                    continue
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
                seen, wx, wy, wz = _voxel_seen(occ_flat, np.int64(occ_map[tid, c, bv, bu, 0]),
                                               np.int64(occ_map[tid, c, bv, bu, 1]),
                                               np.int64(occ_map[tid, c, bv, bu, 2]), cam_centres[c, 0],
                                               cam_centres[c, 1], cam_centres[c, 2], cam_in[c], cam_vox[c, 0],
                                               cam_vox[c, 1], cam_vox[c, 2], cone, c, cx, cy, cz, i, j, k, lower, vs,
                                               nx, ny, nz)
                if wx >= 0:
                    occ_map[tid, c, bv, bu, 0] = wx
                    occ_map[tid, c, bv, bu, 1] = wy
                    occ_map[tid, c, bv, bu, 2] = wz
                if seen:
                    out[i, j, k] = True
                    break


@njit(cache=True, fastmath=False)
def _voxel_seen(occ_flat, kx, ky, kz, ox, oy, oz, cam_inside, cix, ciy, ciz, cone, cam, cx, cy, cz, i, j, k, lower, vs,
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
        use_k = occ_flat[np.uint64((kx * ny + ky) * nz + kz)] and not (kx == i and ky == j and kz == k)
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
        blocked, wx, wy, wz = _segment_blocked(occ_flat, fx, fy, fz, i, j, k, ox, oy, oz, cam_inside, cix, ciy, ciz,
                                               cone, cam, lower, vs, nx, ny, nz)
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


def camera_visibility(occupied: np.ndarray, grid: VoxelGrid, cam2grid: np.ndarray, cam2img: np.ndarray,
                      image_hw: np.ndarray, *, max_range: float | None = None,
                      num_threads: int | None = None) -> np.ndarray:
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
    for 6 cameras of 400 x 225) and the cameras' cone classes, ``C * X * Y * Z`` bytes (3.8 MB for
    6 cameras on the Occ3D grid), with ``8 * X * Y`` bytes of packed occupancy and ``16 * X * Y`` per
    camera being classed (grids of at most 64 layers).
    """
    occ = _check_occupancy(occupied, grid)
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
    cone = np.zeros((n_cams,) + grid.shape, dtype=np.uint8)  # all 0 for a camera outside the grid
    with _numba_threads(threads):
        occ_bits = np.zeros((grid.shape[:2] if grid.shape[2] <= COLUMN_BITS else (0, 0)), np.uint64)
        if occ_bits.size:
            _pack_columns(occ, occ_bits)
        _cone_kernel(occ, occ_bits, cam_vox, cam_in, cone)
        _visibility_kernel(occ, grid.lower, grid.voxel_size, np.ascontiguousarray(grid2cam), centres,
                           cam_vox, cam_in, np.ascontiguousarray(ks), image_hw.astype(np.float64), rng,
                           cone.reshape(n_cams, -1), occ_map, 1.0 / bin_px, out)
    return out
