"""An annotation oracle for the motion split on the real-geometry case (diagnostics, issue 9).

``benchmarks/bench_real_dynamic.py`` labels the real-geometry case (:mod:`shelfocc.robustness.lidar_case`)
with the motion split's decisions replaced by the annotations' (``SceneLabeler.stationary_oracle``): an
object seen in a keyframe is stationary when most of its points lie in the box of a *parked* object
(:func:`~shelfocc.robustness.lidar_case.pin_parked_boxes`: its box moves less than 1 m over the keyframes and
less than 0.5 m between two). Everything after the decisions is the engine's. The oracle separates what the
split loses by its decisions (objects creeping along their own length judged stationary) from what fusing
truly parked objects over the sequence costs.

The boxes are tested in each keyframe's LiDAR frame on the horizontal axes only: the case's ego poses carry
restored heights (``lidar_case.ego_heights``) that the keyframes' own poses lack, which moves z alone.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from shelfocc.core.grid import VoxelGrid
from shelfocc.robustness.lidar_case import box_local, pin_parked_boxes

#: m added to each side of a box's footprint: the points are voxel centres (half a voxel off the surface)
BOX_MARGIN = 0.4


def instance_tokens(keyframes: list, keyframe_of: np.ndarray, centres: np.ndarray, instance: np.ndarray,
                    num_instances: int, margin: float = BOX_MARGIN) -> list:
    """The annotated box of each instance: ``[token or None] * num_instances``.

    Args:
        keyframes: :func:`~shelfocc.robustness.lidar_case.load_keyframes` records (``boxes`` (M, 7) in the
            LiDAR frame, ``box_tokens``, ``lidar2ego``, ``ego2global``).
        keyframe_of: ``(N,) int64`` keyframe index of each point.
        centres: ``(N, 3)`` the points (global frame).
        instance: ``(N,) int64`` instance ``0 .. num_instances-1`` of each point.
        num_instances: number of instances.
        margin: metres added to each side of a box's footprint.

    An instance takes the token of the box of its keyframe that holds the most of its points when that box
    holds at least half of them; else None (an object no box covers).
    """
    centres = np.asarray(centres, np.float64)
    instance = np.asarray(instance, np.int64)
    keyframe_of = np.asarray(keyframe_of, np.int64)
    if not (len(centres) == len(instance) == len(keyframe_of)):
        raise ValueError('centres, instance and keyframe_of must have one entry per point')
    out: list = [None] * int(num_instances)
    order = np.argsort(instance, kind='stable')
    bounds = np.searchsorted(instance[order], np.arange(num_instances + 1))
    for i in range(num_instances):
        idx = order[bounds[i]:bounds[i + 1]]
        if len(idx) == 0:
            continue
        k = int(keyframe_of[idx[0]])
        f = keyframes[k]
        g2l = np.linalg.inv(f['ego2global'] @ f['lidar2ego'])
        pts = centres[idx] @ g2l[:3, :3].T + g2l[:3, 3]
        best, token = 0, None
        for b, tok in zip(np.asarray(f['boxes'], np.float64).reshape(-1, 7), f['box_tokens']):
            wide = b.copy()
            wide[3] += 2 * margin
            wide[4] += 2 * margin
            wide[2], wide[5] = -1e6, 2e6  # horizontal test only (see the module docstring)
            n_in = int(box_local(pts, wide)[0].sum())
            if n_in > best:
                best, token = n_in, str(tok)
        if 2 * best >= len(idx):
            out[i] = token
    return out


class ParkedOracle:
    """``SceneLabeler.stationary_oracle`` from the annotations: an instance is stationary when its box
    (:func:`instance_tokens`) is a parked object's (:func:`~shelfocc.robustness.lidar_case.pin_parked_boxes`).

    ``keyframes``: :func:`~shelfocc.robustness.lidar_case.load_keyframes`; the label engine's frames are
    matched to them by timestamp (a frame of another time raises ``ValueError`` naming it).
    """

    def __init__(self, keyframes: list, margin: float = BOX_MARGIN):
        self.keyframes = keyframes
        self.parked = set(pin_parked_boxes(keyframes)[1])
        self.margin = float(margin)
        self.by_time = {int(f['timestamp']): k for k, f in enumerate(keyframes)}

    def __call__(self, frames: Sequence, ggrid: VoxelGrid, flat: np.ndarray, instance: np.ndarray,
                 frame: np.ndarray, num_instances: int) -> np.ndarray:
        missing = [f.token for f in frames if int(f.timestamp) not in self.by_time]
        if missing:
            raise ValueError(f'ParkedOracle: frames {missing} match no keyframe timestamp')
        kf = np.array([self.by_time[int(f.timestamp)] for f in frames], np.int64)
        flat = np.asarray(flat, np.int64)
        ok = flat >= 0
        ijk = np.stack(np.unravel_index(flat[ok], ggrid.shape), axis=1)
        centres = ggrid.lower + (ijk + 0.5) * ggrid.voxel_size
        tokens = instance_tokens(self.keyframes, kf[np.asarray(frame, np.int64)[ok]], centres,
                                 np.asarray(instance, np.int64)[ok], num_instances, self.margin)
        return np.array([t is not None and t in self.parked for t in tokens], bool)
