"""Camera geometry: projection, unprojection and frame changes.

Frame conventions (stated once, used everywhere in ShelfOcc):

* **camera** (OpenCV): x right, y down, z forward along the optical axis. Depth maps hold z-depth
  (``z`` of the point in this frame), not range along the ray.
* **image**: pixel ``(u, v)``, u to the right, v down; the centre of the top-left pixel is
  ``(0.5, 0.5)`` for unprojection of pixel centres ("pixel ``(c, r)`` covers ``[c, c+1) x [r, r+1)``").
  ``cam2img`` is the 3x3 pinhole matrix ``K``: ``[u, v, 1]^T * z = K [x, y, z]^T``.
* **ego** (nuScenes): origin on the ground under the rear axle, x forward, y left, z up.
* **global**: the nuScenes map frame.

Every rigid transform is a 4x4 matrix named ``a2b`` that maps homogeneous points of frame ``a``
to frame ``b``: ``p_b = a2b @ p_a``; so ``cam2global = ego2global @ cam2ego``. A pixel with depth
``D`` unprojects to ``P = cam2global @ [D * K^-1 [u, v, 1]^T; 1]``.
"""
from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, DTypeLike


def check_rigid(mat: ArrayLike, name: str = 'matrix', tol: float = 1e-3) -> np.ndarray:
    """Validate a 4x4 rigid transform; returns it as ``(4, 4) float64``.

    Raises ``ValueError`` naming ``name`` for a wrong shape, non-finite entries, a non-orthonormal
    rotation, a reflection or a bottom row other than ``[0, 0, 0, 1]``.
    """
    m = np.asarray(mat, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f'{name}: expected a 4x4 matrix, got shape {m.shape}')
    if not np.all(np.isfinite(m)):
        raise ValueError(f'{name}: non-finite entries')
    if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-6):
        raise ValueError(f'{name}: bottom row is {m[3]}, not [0, 0, 0, 1]')
    r = m[:3, :3]
    det = float(np.dot(np.cross(r[0], r[1]), r[2]))
    if not np.allclose(r @ r.T, np.eye(3), atol=tol) or det < 0:
        raise ValueError(f'{name}: rotation part is not a proper rotation (det={det:.4f})')
    return m


def check_intrinsics(mat: ArrayLike, name: str = 'cam2img') -> np.ndarray:
    """Validate a pinhole matrix (3x3, or the 3x3 block of a 4x4); returns ``(3, 3) float64``."""
    k = np.asarray(mat, dtype=np.float64)
    if k.shape == (4, 4):
        k = k[:3, :3]
    if k.shape != (3, 3):
        raise ValueError(f'{name}: expected a 3x3 matrix, got shape {k.shape}')
    if not np.all(np.isfinite(k)):
        raise ValueError(f'{name}: non-finite entries')
    if abs(float(np.dot(np.cross(k[0], k[1]), k[2]))) < 1e-9 or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(f'{name}: singular or non-positive focal lengths ({k[0, 0]}, {k[1, 1]})')
    if not np.allclose(k[2], [0, 0, 1], atol=1e-6):
        raise ValueError(f'{name}: last row is {k[2]}, not [0, 0, 1]')
    return k


def invert_rigid(a2b: np.ndarray) -> np.ndarray:
    """``b2a`` of a 4x4 rigid transform, ``[R^T, -R^T t]`` (no LAPACK call; ``(4, 4) float64``)."""
    m = np.asarray(a2b, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = m[:3, :3].T
    out[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return out


def cam2grid(ego2global: ArrayLike, cam_ego2global: ArrayLike | None, cam2ego: ArrayLike,
             rigid: bool = True) -> np.ndarray:
    """Camera-to-grid transforms ``inv(ego2global) @ cam_ego2global @ cam2ego``.

    The grid frame is the keyframe's ego frame (pose ``ego2global``, LiDAR time). A camera exposed at
    its own timestamp carries the ego pose of that moment, ``cam_ego2global``: a camera point goes
    camera -> ego at camera time -> global -> ego at keyframe time.

    Args:
        ego2global: ``(4, 4)`` keyframe ego pose.
        cam_ego2global: ``(*, 4, 4)`` ego pose at each camera's timestamp, or ``None`` when the
            cameras share the keyframe's pose: the result is then ``cam2ego`` itself (exactly).
        cam2ego: ``(*, 4, 4)`` camera extrinsics, the same leading shape ``*`` as ``cam_ego2global``
            (e.g. ``(C, 4, 4)`` for ``C`` cameras or ``(4, 4)`` for one).
        rigid: ``ego2global`` is a checked rigid transform (:func:`check_rigid`): it is inverted in
            closed form (:func:`invert_rigid`) and applied to ``cam2global = cam_ego2global @
            cam2ego``, the label engine's order. False: any invertible 4x4 (infos whose poses are
            not checked): ``np.linalg.inv(ego2global) @ cam_ego2global``, then ``@ cam2ego``. The two
            differ by rounding only (~1e-15); each stays as its callers computed it before, so the
            labels built with it do not change by a bit.

    Returns:
        ``(*, 4, 4) float64`` camera-to-grid matrices.

    Raises:
        ValueError naming the argument on a shape other than the above.
    """
    e2g = np.asarray(ego2global, dtype=np.float64)
    c2e = np.asarray(cam2ego, dtype=np.float64)
    if e2g.shape != (4, 4):
        raise ValueError(f'ego2global: expected (4, 4), got shape {e2g.shape}')
    if c2e.ndim < 2 or c2e.shape[-2:] != (4, 4):
        raise ValueError(f'cam2ego: expected (*, 4, 4), got shape {c2e.shape}')
    if cam_ego2global is None:
        return c2e.copy()
    ce2g = np.asarray(cam_ego2global, dtype=np.float64)
    if ce2g.shape != c2e.shape:
        raise ValueError(f'cam_ego2global: expected the shape of cam2ego {c2e.shape}, got {ce2g.shape}')
    g2e = invert_rigid(e2g) if rigid else np.linalg.inv(e2g)
    out = np.empty(c2e.shape, dtype=np.float64)
    flat = out.reshape(-1, 4, 4)
    # one 2-D product at a time, in the documented order (batched matmul may round differently)
    for i, (a, b) in enumerate(zip(ce2g.reshape(-1, 4, 4), c2e.reshape(-1, 4, 4))):
        flat[i] = g2e @ (a @ b) if rigid else (g2e @ a) @ b
    return out


def invert_intrinsics(cam2img: np.ndarray) -> np.ndarray:
    """``K^-1`` of an upper-triangular pinhole matrix in closed form (``(3, 3) float64``)."""
    k = np.asarray(cam2img, dtype=np.float64)
    fx, s, cx, fy, cy = k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]
    if k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0:
        return np.linalg.inv(k)
    return np.array([[1 / fx, -s / (fx * fy), (s * cy - cx * fy) / (fx * fy)],
                     [0.0, 1 / fy, -cy / fy],
                     [0.0, 0.0, 1.0]])


def scale_intrinsics(cam2img: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Intrinsics of an image resized by ``(sx, sy)`` (new size = old size * s).

    Pixel edges scale, so with pixel-centre coordinates ``u' = sx * u`` holds for the continuous
    image plane: ``fx' = sx fx``, ``cx' = sx cx`` (likewise for y). ``(3, 3) float64``.
    """
    k = check_intrinsics(cam2img).copy()
    k[0] *= sx
    k[1] *= sy
    return k


def transform_points(a2b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to ``(N, 3)`` points; returns ``(N, 3)`` of ``points.dtype`` (float)."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must be (N, 3), got {points.shape}')
    a2b = np.asarray(a2b)
    out = points @ a2b[:3, :3].T.astype(points.dtype) + a2b[:3, 3].astype(points.dtype)
    return out


def pixel_rays(cam2img: np.ndarray, height: int, width: int) -> np.ndarray:
    """``(H, W, 3) float64`` camera-frame rays ``K^-1 [u, v, 1]`` through pixel centres (z = 1)."""
    k_inv = invert_intrinsics(check_intrinsics(cam2img))
    u = np.arange(width, dtype=np.float64) + 0.5
    v = np.arange(height, dtype=np.float64) + 0.5
    uu, vv = np.meshgrid(u, v)
    pix = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    return pix @ k_inv.T


def unproject_depth(depth: np.ndarray, cam2img: np.ndarray, cam2world: np.ndarray,
                    valid: np.ndarray | None = None, dtype: DTypeLike = np.float32
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Unproject a z-depth map to 3D points.

    Args:
        depth: ``(H, W)`` z-depth in metres.
        cam2img: ``(3, 3)`` intrinsics at the depth map's resolution.
        cam2world: ``(4, 4)`` camera-to-target-frame transform (e.g. ``cam2global``).
        valid: optional ``(H, W) bool``; default: finite and > 0.

    Returns:
        ``(points, pix)``: ``(N, 3)`` points in the target frame (``dtype``) and ``(N,) int64``
        flat pixel indices ``row * W + col`` of the valid pixels, in raster order.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f'depth must be (H, W), got {depth.shape}')
    if valid is None:
        valid = np.isfinite(depth) & (depth > 0)
    pix = np.flatnonzero(valid)
    h, w = depth.shape
    k_inv = invert_intrinsics(check_intrinsics(cam2img))
    out = np.empty((len(pix), 3), dtype=dtype)
    _unproject(np.ascontiguousarray(depth).reshape(-1), pix, w, k_inv,
               np.asarray(cam2world, dtype=np.float64), out)
    return out, pix


@nb.njit(cache=True)
def _unproject(depth, pix, w, k_inv, c2w, out):
    for n in range(pix.shape[0]):
        p = pix[n]
        u = (p % w) + 0.5
        v = (p // w) + 0.5
        d = np.float64(depth[p])
        x = (k_inv[0, 0] * u + k_inv[0, 1] * v + k_inv[0, 2]) * d
        y = (k_inv[1, 0] * u + k_inv[1, 1] * v + k_inv[1, 2]) * d
        z = (k_inv[2, 0] * u + k_inv[2, 1] * v + k_inv[2, 2]) * d
        for a in range(3):
            out[n, a] = c2w[a, 0] * x + c2w[a, 1] * y + c2w[a, 2] * z + c2w[a, 3]


def project_points(points: np.ndarray, cam2img: np.ndarray, world2cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project ``(N, 3)`` points; returns ``(uv (N, 2) float64, z (N,) float64)`` (z-depth)."""
    cam = transform_points(np.asarray(world2cam, dtype=np.float64), np.asarray(points, dtype=np.float64))
    k = check_intrinsics(cam2img)
    z = cam[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        uv = (cam @ k.T)[:, :2] / z[:, None]
    return uv, z


def camera_center(cam2world: np.ndarray) -> np.ndarray:
    """``(3,) float64`` optical centre of a camera in the target frame."""
    return np.asarray(cam2world, dtype=np.float64)[:3, 3].copy()
