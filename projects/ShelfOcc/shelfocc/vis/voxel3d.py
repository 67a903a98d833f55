"""Software-rendered 3D view of a label grid: orthographic voxel cubes, painter's algorithm, OpenCV.

The camera looks at the grid centre from azimuth ``azimuth_deg`` (counter-clockwise from +x in the
grid frame, 180 = from behind the ego) and elevation ``elevation_deg`` above the horizon. Voxels are
drawn back to front (sorted by the depth of their centres along the view direction, which orders
equal axis-aligned cubes correctly under an orthographic view); only faces that point towards the
camera and touch an empty neighbour are filled. Top faces keep the palette colour, the two visible
side faces are darkened.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import OCC3D_NUSCENES, ClassSet
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.vis.palette import BACKGROUND_BGR, class_palette_bgr

# unit-cube corners (x, y, z) in {0, 1}^3 of each face, keyed by outward normal
_FACES = {
    (1, 0, 0): [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],
    (-1, 0, 0): [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)],
    (0, 1, 0): [(0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)],
    (0, -1, 0): [(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)],
    (0, 0, 1): [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    (0, 0, -1): [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)],
}


@dataclass(frozen=True)
class OrthoView:
    """An orthographic camera: ``uv = scale * [p . right, -(p . up)] + offset``.

    Attributes:
        azimuth_deg, elevation_deg: direction from the scene towards the camera.
        scale: pixels per metre; offset: ``(2,)`` pixel position of the world origin.
    """

    azimuth_deg: float = 200.0
    elevation_deg: float = 40.0
    scale: float = 8.0
    offset: tuple = (0.0, 0.0)

    @property
    def to_camera(self) -> np.ndarray:
        """``(3,)`` unit vector from the scene towards the camera (larger ``p . d`` = nearer)."""
        a, e = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(right (3,), up (3,))`` image axes in the world frame."""
        d = self.to_camera
        right = np.cross(-d, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, -d)
        return right, up

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 3)`` world points -> ``(uv (N, 2) float64 pixels, depth (N,) float64)``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        right, up = self.axes()
        uv = np.stack([p @ right, -(p @ up)], axis=1) * self.scale + np.asarray(self.offset)
        return uv, p @ self.to_camera


def fit_view(grid: VoxelGrid, image_hw: tuple[int, int] = (720, 960), azimuth_deg: float = 200.0,
             elevation_deg: float = 40.0, margin: int = 10) -> OrthoView:
    """The :class:`OrthoView` that fits the whole grid box into an image of ``image_hw``."""
    lo, hi = grid.lower, grid.upper
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    unit = OrthoView(azimuth_deg, elevation_deg, 1.0, (0.0, 0.0))
    uv, _ = unit.project(corners)
    span = uv.max(axis=0) - uv.min(axis=0)
    h, w = image_hw
    s = min((w - 2 * margin) / span[0], (h - 2 * margin) / span[1])
    centre = (uv.max(axis=0) + uv.min(axis=0)) / 2 * s
    return OrthoView(azimuth_deg, elevation_deg, float(s), (w / 2 - centre[0], h / 2 - centre[1]))


def render_voxels_3d(semantics: np.ndarray, grid: VoxelGrid = OCC3D_GRID, mask: ArrayLike | None = None,
                     image_hw: tuple[int, int] = (720, 960), view: OrthoView | None = None,
                     side_shades: tuple[float, float] = (0.78, 0.58), class_set: ClassSet | None = None) -> np.ndarray:
    """3D render of the occupied voxels.

    Args:
        semantics: ``(X, Y, Z)`` labels of ``grid`` and ``class_set`` (default Occ3D-nuScenes; its free
            label and values past its labels are empty; colours are its palette's).
        mask: optional ``(X, Y, Z)`` bool-like; voxels outside it are not drawn.
        image_hw: output size ``(H, W)``.
        view: camera; default :func:`fit_view` of the grid.
        side_shades: brightness of the two visible side-face orientations.

    Returns:
        ``(H, W, 3) uint8`` BGR.
    """
    import cv2
    sem = np.asarray(semantics)
    if sem.shape != grid.shape:
        raise ValueError(f'semantics shape {sem.shape} != grid shape {grid.shape}')
    h, w = image_hw
    view = view or fit_view(grid, image_hw)
    class_set = class_set or OCC3D_NUSCENES
    occ = (sem != class_set.free) & (sem < class_set.num_classes)
    if mask is not None:
        occ &= np.asarray(mask).astype(bool)
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = BACKGROUND_BGR
    d = view.to_camera
    faces = [n for n in _FACES if np.dot(n, d) > 1e-9]
    sides = sorted((n for n in faces if n[2] == 0), key=lambda n: -abs(np.dot(n, d)))
    side_rank = {n: i for i, n in enumerate(sides)}
    padded = np.pad(occ, 1, constant_values=False)
    idx = np.argwhere(occ)
    if not len(idx):
        return img
    exposed = []
    for n in faces:
        nb = padded[idx[:, 0] + 1 + n[0], idx[:, 1] + 1 + n[1], idx[:, 2] + 1 + n[2]]
        exposed.append(~nb)
    exposed = np.stack(exposed, axis=1)  # (N, F)
    keep = exposed.any(axis=1)
    idx, exposed = idx[keep], exposed[keep]
    vs = grid.voxel_size
    base = grid.lower + idx * vs
    _, depth = view.project(base + vs / 2)
    order = np.argsort(depth, kind='stable')
    colours = class_palette_bgr(class_set)[sem[idx[:, 0], idx[:, 1], idx[:, 2]]].astype(np.float64)
    polys, shades = [], []
    for n in faces:
        corners = np.array(_FACES[n], dtype=np.float64) * vs
        uv, _ = view.project((base[:, None, :] + corners[None]).reshape(-1, 3))
        polys.append(np.round(uv.reshape(-1, 4, 2) * 16).astype(np.int32))  # 4 fractional bits
        shades.append(1.0 if n[2] == 1 else side_shades[min(side_rank.get(n, 1), 1)])
    for v in order:
        for f in range(len(faces)):
            if exposed[v, f]:
                c = tuple(int(round(x)) for x in colours[v] * shades[f])
                cv2.fillConvexPoly(img, polys[f][v], c, lineType=cv2.LINE_8, shift=4)
    return img
