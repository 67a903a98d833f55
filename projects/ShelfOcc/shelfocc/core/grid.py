"""Axis-aligned voxel grids.

A :class:`VoxelGrid` is a box ``[x_min, y_min, z_min, x_max, y_max, z_max]`` (metres) cut into cubes
of ``voxel_size``. Voxel ``(i, j, k)`` covers ``lower + [i, j, k] * voxel_size`` to
``lower + ([i, j, k] + 1) * voxel_size``; its centre is ``lower + ([i, j, k] + 0.5) * voxel_size``.
Arrays over a grid are indexed ``[x, y, z]``. The default is the Occ3D-nuScenes grid
(``[-40, -40, -1, 40, 40, 5.4]``, 0.4 m, 200 x 200 x 16) in the ego frame of a keyframe.

Presets (:data:`GRID_PRESETS`), from the Occ3D README (github.com/Tsinghua-MARS-Lab/Occ3D, tables
"Occ3D-nuScenes" and "Occ3D-Waymo"): ``occ3d-nuscenes`` as above; ``occ3d-waymo`` its 0.4 m release
(``*_04.npz``: range ``[-40, -40, -1, 40, 40, 5.4]``, 200 x 200 x 16; the same box as nuScenes, in
Waymo's vehicle frame). The Waymo 0.1 x 0.1 x 0.2 m release has non-cubic voxels, which
:class:`VoxelGrid` does not represent. ``sscbench-kitti360``: ``[0, -25.6, -2, 51.2, 25.6, 4.4]``,
0.2 m, 256 x 256 x 32 (github.com/ai4ce/SSCBench, ``dataset/KITTI-360/README.md``: "256x256x32. Each
voxel is a 0.2x0.2x0.2 meter cube"; the range as SSCBench-KITTI-360 configs write
``point_cloud_range``), in KITTI-360's **Velodyne frame**: x forward, y left, z up with the origin
at the LiDAR, about 1.73 m above the road, not on the ground (so the road is near z = -1.73, layer 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

OCC3D_RANGE = (-40.0, -40.0, -1.0, 40.0, 40.0, 5.4)
OCC3D_VOXEL_SIZE = 0.4


@dataclass(frozen=True)
class VoxelGrid:
    """A regular voxel grid.

    Attributes:
        pc_range: ``(x_min, y_min, z_min, x_max, y_max, z_max)`` in metres. Each extent must be a
            whole number of voxels (to 1e-6 m).
        voxel_size: Edge length of a cubic voxel in metres.
    """

    pc_range: tuple = OCC3D_RANGE
    voxel_size: float = OCC3D_VOXEL_SIZE

    def __post_init__(self):
        rng = tuple(float(v) for v in self.pc_range)
        if len(rng) != 6:
            raise ValueError(f'pc_range needs 6 numbers, got {self.pc_range!r}')
        if not self.voxel_size > 0:
            raise ValueError(f'voxel_size must be positive, got {self.voxel_size!r}')
        object.__setattr__(self, 'pc_range', rng)
        object.__setattr__(self, 'voxel_size', float(self.voxel_size))
        ext = (np.array(rng[3:]) - np.array(rng[:3])) / self.voxel_size
        if np.any(ext < 1) or np.any(np.abs(ext - np.round(ext)) > 1e-6):
            raise ValueError(f'pc_range {rng} is not a whole number of {self.voxel_size} m voxels')

    @property
    def lower(self) -> np.ndarray:
        """``(3,) float64`` lower corner."""
        return np.array(self.pc_range[:3], dtype=np.float64)

    @property
    def upper(self) -> np.ndarray:
        """``(3,) float64`` upper corner."""
        return np.array(self.pc_range[3:], dtype=np.float64)

    @property
    def shape(self) -> tuple:
        """``(X, Y, Z)`` number of voxels per axis."""
        ext = (self.upper - self.lower) / self.voxel_size
        return tuple(int(v) for v in np.round(ext))

    @property
    def num_voxels(self) -> int:
        x, y, z = self.shape
        return x * y * z

    def to_dict(self) -> dict:
        """JSON-ready record: ``pc_range``, ``voxel_size``, ``shape``."""
        return {'pc_range': list(self.pc_range), 'voxel_size': self.voxel_size, 'shape': list(self.shape)}

    def points_to_indices(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Voxel indices of points.

        Args:
            points: ``(N, 3)`` float, in the grid's frame.

        Returns:
            ``(idx, inside)``: ``(N, 3) int64`` indices ``floor((p - lower) / voxel_size)`` and an
            ``(N,) bool`` mask of points inside the grid. A point exactly on the upper face is
            outside (half-open voxels), so no index ever equals the shape.
        """
        points = np.asarray(points)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f'points must be (N, 3), got {points.shape}')
        idx = np.floor((points - self.lower) / self.voxel_size).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=1)
        return idx, inside

    def centers(self) -> np.ndarray:
        """``(X, Y, Z, 3) float64`` voxel centres."""
        axes = [self.lower[a] + (np.arange(n) + 0.5) * self.voxel_size for a, n in enumerate(self.shape)]
        return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1)

    def flat_index(self, idx: np.ndarray) -> np.ndarray:
        """``(N,) int64`` C-order flat index of ``(N, 3)`` in-range voxel indices."""
        return np.ravel_multi_index(tuple(np.asarray(idx, dtype=np.int64).T), self.shape)


OCC3D_GRID = VoxelGrid()
OCC3D_WAYMO_GRID = VoxelGrid((-40.0, -40.0, -1.0, 40.0, 40.0, 5.4), 0.4)
SSCBENCH_KITTI360_GRID = VoxelGrid((0.0, -25.6, -2.0, 51.2, 25.6, 4.4), 0.2)
#: The grid presets by name (the names of :data:`shelfocc.core.classes.CLASS_SETS`).
GRID_PRESETS = {'occ3d-nuscenes': OCC3D_GRID, 'occ3d-waymo': OCC3D_WAYMO_GRID,
                'sscbench-kitti360': SSCBENCH_KITTI360_GRID}


def get_grid(name: str) -> VoxelGrid:
    """The preset grid called ``name``; ``KeyError`` listing the presets."""
    if name not in GRID_PRESETS:
        raise KeyError(f'unknown grid preset {name!r}; presets: {", ".join(GRID_PRESETS)}')
    return GRID_PRESETS[name]


def covering_grid(bounds_min: ArrayLike, bounds_max: ArrayLike, voxel_size: float,
                  anchor: ArrayLike = (0.0, 0.0, 0.0)) -> VoxelGrid:
    """The smallest grid of ``voxel_size`` voxels aligned to ``anchor`` containing a box.

    Args:
        bounds_min, bounds_max: ``(3,)`` corners of the box to cover.
        voxel_size: voxel edge in metres.
        anchor: ``(3,)`` a point that lies on voxel corners (grid alignment).
    """
    lo = np.asarray(bounds_min, dtype=np.float64)
    hi = np.asarray(bounds_max, dtype=np.float64)
    anchor = np.asarray(anchor, dtype=np.float64)
    if np.any(hi <= lo):
        raise ValueError(f'empty box {lo} .. {hi}')
    lo_i = np.floor((lo - anchor) / voxel_size)
    hi_i = np.maximum(np.ceil((hi - anchor) / voxel_size), lo_i + 1)
    rng = tuple(anchor + lo_i * voxel_size) + tuple(anchor + hi_i * voxel_size)
    return VoxelGrid(pc_range=rng, voxel_size=voxel_size)
