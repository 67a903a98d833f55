"""Input checks shared by the ray kernels' Python entry points."""
from __future__ import annotations

import numpy as np

from shelfocc.core.grid import VoxelGrid


def _check_points(name: str, arr, dtypes: tuple) -> np.ndarray:
    """``arr`` as a C-contiguous ``(N, 3)`` array of one of ``dtypes`` (converted to ``dtypes[0]``
    otherwise)."""
    arr = np.asarray(arr)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f'{name} must be (N, 3), got shape {arr.shape}')
    if arr.dtype not in dtypes:
        arr = arr.astype(dtypes[0])
    return np.ascontiguousarray(arr)


def _check_occupancy(occupied, grid: VoxelGrid) -> np.ndarray:
    """``occupied`` as a C-contiguous ``(X, Y, Z) bool`` array of ``grid.shape``."""
    if not isinstance(grid, VoxelGrid):
        raise TypeError(f'grid must be a VoxelGrid, got {type(grid).__name__}')
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != grid.shape:
        raise ValueError(f'occupied must have the grid shape {grid.shape}, got {occ.shape}')
    return occ
