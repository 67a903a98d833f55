"""A nuScenes-like camera rig and LiDAR mount (numbers inspired by, not copied from, nuScenes).

Cameras are OpenCV (x right, y down, z forward); ``cam2ego`` places them in the nuScenes ego frame
(x forward, y left, z up, origin on the ground under the rear axle). Intrinsics are given at
1600x900 and scaled to the requested image size with :func:`shelfocc.core.geometry.scale_intrinsics`.
Cameras fire in sequence around the keyframe (LiDAR) time, as in nuScenes: ``time_offset_us``.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from shelfocc.core.geometry import scale_intrinsics

FULL_HW = (900, 1600)


@dataclass(frozen=True)
class CameraSpec:
    """One camera of the rig.

    Attributes:
        name: nuScenes channel name.
        xyz: position in the ego frame (m).
        yaw_deg: optical-axis heading in the ego frame (0 = forward, > 0 to the left).
        pitch_deg: optical-axis elevation (> 0 up).
        focal: focal length in pixels at 1600x900.
        cx, cy: principal point at 1600x900.
        time_offset_us: camera timestamp minus keyframe timestamp.
    """

    name: str
    xyz: tuple
    yaw_deg: float
    pitch_deg: float
    focal: float
    cx: float
    cy: float
    time_offset_us: int


RIG = (
    CameraSpec('CAM_FRONT', (1.70, 0.02, 1.51), 0.0, -0.3, 1266.0, 816.0, 491.0, -35_000),
    CameraSpec('CAM_FRONT_RIGHT', (1.55, -0.49, 1.50), -55.0, -0.8, 1261.0, 808.0, 495.0, -27_000),
    CameraSpec('CAM_FRONT_LEFT', (1.52, 0.50, 1.51), 55.0, 0.1, 1272.0, 826.0, 480.0, -43_000),
    CameraSpec('CAM_BACK', (0.03, 0.00, 1.58), 180.0, 0.9, 809.0, 829.0, 482.0, -10_000),
    CameraSpec('CAM_BACK_LEFT', (1.04, 0.49, 1.59), 110.0, -0.9, 1257.0, 792.0, 493.0, -500),
    CameraSpec('CAM_BACK_RIGHT', (1.02, -0.48, 1.56), -110.0, -0.9, 1259.0, 807.0, 501.0, -20_000),
)
RIG_BY_NAME = {c.name: c for c in RIG}

#: LiDAR mount, ``(4, 4)`` lidar -> ego; LIDAR_TOP axes as in nuScenes: x right, y forward, z up.
LIDAR2EGO = np.array([[0.0, 1.0, 0.0, 0.94],
                      [-1.0, 0.0, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 1.84],
                      [0.0, 0.0, 0.0, 1.0]])


def cam2ego(spec: CameraSpec) -> np.ndarray:
    """``(4, 4) float64`` OpenCV camera -> ego transform of a rig camera."""
    yaw, pitch = math.radians(spec.yaw_deg), math.radians(spec.pitch_deg)
    fwd = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(fwd, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = right, down, fwd
    m[:3, 3] = spec.xyz
    return m


def cam2img(spec: CameraSpec, hw: Sequence[int]) -> np.ndarray:
    """``(3, 3) float64`` intrinsics of a rig camera at image size ``hw = (H, W)``."""
    k = np.array([[spec.focal, 0.0, spec.cx], [0.0, spec.focal, spec.cy], [0.0, 0.0, 1.0]])
    return scale_intrinsics(k, hw[1] / FULL_HW[1], hw[0] / FULL_HW[0])


def get_cameras(names: Iterable[str]) -> list[CameraSpec]:
    """Rig specs for camera names; ``KeyError`` names an unknown camera."""
    out = []
    for n in names:
        if n not in RIG_BY_NAME:
            raise KeyError(f'unknown camera {n!r}; the rig has {list(RIG_BY_NAME)}')
        out.append(RIG_BY_NAME[n])
    return out
