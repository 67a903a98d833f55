"""RayIoU (SparseOcc, "Fully Sparse 3D Occupancy Prediction") on the CPU.

Definition (followed exactly; see ``docs/conventions.md`` section 2):

* **Rays**: 39 pitch angles x 360 azimuths (1 degree steps from 0) = 14,040 unit directions per
  origin (:func:`ray_directions`). Pitches start at ``-(pi/2 - atan(k + 1))`` for ``k = 0..9``; then
  the last step is repeated until the pitch reaches 0.21 rad (the nuScenes LiDAR field of view).
* **Origins**: the LiDAR positions of every keyframe of the same scene (past and future, the
  current one included), expressed in the current ego frame; those with ``|x| < 39`` and
  ``|y| < 39`` m are kept, and if more than 8 remain, 8 are taken evenly,
  ``round(linspace(0, n - 1, 8))`` (:func:`select_ray_origins`).
* **Casting**: each ray goes (exact 3D DDA, :func:`shelfocc.core.raycast.cast_first_hit`) to the
  first voxel with label != 17; its depth is where the ray exits that voxel and its label that
  voxel's label. No hit: the distance to the grid exit and label free. Prediction and GT are cast
  the same way; ``mask_camera`` is not used.
* **Scoring**: rays whose GT label is free are dropped. Per class ``c`` and threshold ``t`` in
  ``{1, 2, 4}`` m: ``TP`` = rays with both labels ``c`` and ``|d_pred - d_gt| < t``;
  ``IoU = TP / (N_gt_c + N_pred_c - TP)``, counts accumulated over the whole set. ``RayIoU@t`` =
  nanmean over the 17 non-free classes (and, reported beside it, over the 15 classes of the
  15-class tables: the same per-class IoUs, classes 0 and 12 left out of the mean); ``mRayIoU`` =
  mean over the thresholds.

For exact distributed evaluation, per sample call :func:`rayiou_counts` (a small
``(2 + T, 18) int64`` record), sum records with :func:`sum_ray_counts` and score with
:func:`rayiou_scores`. Pure numpy (+ the numba ray kernel), no I/O.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core import raycast
from shelfocc.core.classes import FREE, NUM_CLASSES, OCC3D_CLASSES
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.metrics import MIOU15_CLASSES, MIOU17_CLASSES, label_pair, sum_records
from shelfocc.core.sequences import group_by_scene

RAYIOU_THRESHOLDS = (1.0, 2.0, 4.0)
NUM_AZIMUTHS = 360
#: Upper end of the pitch schedule (rad): the top of the nuScenes LiDAR field of view.
MAX_PITCH = 0.21
#: Origins farther than this from the ego (|x| or |y|, metres) are not used.
ORIGIN_XY_LIMIT = 39.0
MAX_ORIGINS = 8

#: Row layout of a per-sample count record: ``[N_gt, N_pred, TP@t0, TP@t1, ...]``.
ROW_GT, ROW_PRED, ROW_TP0 = 0, 1, 2


def pitch_angles() -> np.ndarray:
    """``(39,) float64`` pitch angles (rad, negative = downwards) of the SparseOcc ray set."""
    pitches = [-(math.pi / 2 - math.atan(k + 1)) for k in range(10)]
    while pitches[-1] < MAX_PITCH:
        pitches.append(pitches[-1] + (pitches[-1] - pitches[-2]))
    return np.array(pitches, dtype=np.float64)


def ray_directions() -> np.ndarray:
    """``(14040, 3) float64`` unit ray directions in the ego frame (x forward, y left, z up).

    Ordered pitch-major: ray ``i`` has pitch ``pitch_angles()[i // 360]`` and azimuth
    ``(i % 360)`` degrees, counter-clockwise from +x; ``d = (cos p cos a, cos p sin a, sin p)``.
    """
    pitch = pitch_angles()[:, None]
    azim = np.deg2rad(np.arange(NUM_AZIMUTHS, dtype=np.float64))[None, :]
    dirs = np.stack([np.cos(pitch) * np.cos(azim), np.cos(pitch) * np.sin(azim),
                     np.sin(pitch) * np.ones_like(azim)], axis=-1)
    return dirs.reshape(-1, 3)


def lidar_positions(ego2global: np.ndarray, lidar2ego: np.ndarray, ref_index: int) -> np.ndarray:
    """LiDAR positions of a scene's keyframes in the ego frame of keyframe ``ref_index``.

    Args:
        ego2global: ``(N, 4, 4)`` ego-to-global transform of each keyframe (LiDAR timestamp).
        lidar2ego: ``(N, 4, 4)`` (or one ``(4, 4)`` for all) LiDAR-to-ego calibration.
        ref_index: index of the current keyframe.

    Returns:
        ``(N, 3) float64``: ``inv(ego2global[ref]) @ ego2global[i] @ lidar2ego[i] @ [0, 0, 0, 1]``.
    """
    e2g = np.asarray(ego2global, dtype=np.float64)
    if e2g.ndim != 3 or e2g.shape[1:] != (4, 4):
        raise ValueError(f'ego2global must be (N, 4, 4), got {e2g.shape}')
    l2e = np.asarray(lidar2ego, dtype=np.float64)
    if l2e.shape == (4, 4):
        l2e = np.broadcast_to(l2e, e2g.shape)
    if l2e.shape != e2g.shape:
        raise ValueError(f'lidar2ego must be (4, 4) or {e2g.shape}, got {l2e.shape}')
    n = e2g.shape[0]
    if not 0 <= ref_index < n:
        raise IndexError(f'ref_index {ref_index} outside 0..{n - 1}')
    lidar_global = np.einsum('nij,nj->ni', e2g, l2e[:, :, 3])  # (N, 4) homogeneous
    global2ref = np.linalg.inv(e2g[ref_index])
    return (lidar_global @ global2ref.T)[:, :3]


def select_ray_origins(ego2global: np.ndarray, lidar2ego: np.ndarray, ref_index: int,
                       xy_limit: float = ORIGIN_XY_LIMIT, max_origins: int = MAX_ORIGINS) -> np.ndarray:
    """RayIoU origins of keyframe ``ref_index``: the scene's LiDAR positions in its ego frame.

    Args:
        ego2global: ``(N, 4, 4)`` ego poses of **all keyframes of the scene in time order**.
        lidar2ego: ``(N, 4, 4)`` or ``(4, 4)`` LiDAR calibration.
        ref_index: the current keyframe.
        xy_limit: keep positions with ``|x| < xy_limit`` and ``|y| < xy_limit`` (metres).
        max_origins: if more remain, take ``round(linspace(0, n - 1, max_origins))`` of them.

    Returns:
        ``(K, 3) float64`` origins in the current ego frame, ``K <= max_origins``, in time order.
    """
    pos = lidar_positions(ego2global, lidar2ego, ref_index)
    keep = (np.abs(pos[:, 0]) < xy_limit) & (np.abs(pos[:, 1]) < xy_limit)
    pos = pos[keep]
    if len(pos) > max_origins:
        pick = np.round(np.linspace(0, len(pos) - 1, max_origins)).astype(np.int64)
        pos = pos[pick]
    return pos


def cast_labels(semantics: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                grid: VoxelGrid = OCC3D_GRID, free: int = FREE) -> tuple[np.ndarray, np.ndarray]:
    """Cast every direction from every origin to the first non-free voxel.

    Args:
        semantics: ``(X, Y, Z)`` integer labels of ``grid`` (``free`` = empty).
        origins: ``(K, 3) float64`` ray origins in the grid's frame.
        directions: ``(R, 3) float64`` unit directions.

    Returns:
        ``(labels (K * R,) int64, distance (K * R,) float64)``, origin-major: the label of the hit
        voxel (``free`` when nothing is hit) and the distance at which the ray exits it (the grid
        exit when nothing is hit).
    """
    semantics = np.asarray(semantics)
    if semantics.shape != grid.shape:
        raise ValueError(f'semantics shape {semantics.shape} != grid shape {grid.shape}')
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    k, r = len(origins), len(directions)
    ray_o = np.repeat(origins, r, axis=0)
    ray_d = np.tile(directions, (k, 1))
    hit, dist = raycast.cast_first_hit(semantics != free, grid, ray_o, ray_d)
    hit = np.asarray(hit, dtype=np.int64)
    labels = np.full(hit.shape, free, dtype=np.int64)
    ok = hit >= 0
    labels[ok] = semantics.reshape(-1)[hit[ok]]
    return labels, np.asarray(dist, dtype=np.float64)


def ray_counts_from_casts(pred_labels: np.ndarray, pred_dist: np.ndarray, gt_labels: np.ndarray,
                          gt_dist: np.ndarray, thresholds: Sequence[float] = RAYIOU_THRESHOLDS,
                          num_classes: int = NUM_CLASSES,
                          free: int = FREE) -> np.ndarray:
    """Per-class ray counts of one sample from cast results (same rays for prediction and GT).

    Args:
        pred_labels, gt_labels: ``(N,)`` integer labels of the first hit (``free`` = no hit).
        pred_dist, gt_dist: ``(N,)`` float depths.
        thresholds: ``(T,)`` depth tolerances in metres.

    Returns:
        ``(2 + T, num_classes) int64``: row 0 ``N_gt`` and row 1 ``N_pred`` per class, rows
        ``2 + j`` the true positives at ``thresholds[j]``, all over the rays whose GT is not free.
    """
    pl = np.asarray(pred_labels, dtype=np.int64)
    gl = np.asarray(gt_labels, dtype=np.int64)
    pd = np.asarray(pred_dist, dtype=np.float64)
    gd = np.asarray(gt_dist, dtype=np.float64)
    if not (pl.shape == gl.shape == pd.shape == gd.shape) or pl.ndim != 1:
        raise ValueError(f'cast arrays must be (N,) of one length, got {pl.shape}, {pd.shape}, '
                         f'{gl.shape}, {gd.shape}')
    valid = gl != free
    pl, gl, pd, gd = pl[valid], gl[valid], pd[valid], gd[valid]
    out = np.zeros((ROW_TP0 + len(thresholds), num_classes), dtype=np.int64)
    out[ROW_GT] = np.bincount(gl, minlength=num_classes)[:num_classes]
    out[ROW_PRED] = np.bincount(pl, minlength=num_classes)[:num_classes]
    same = pl == gl
    err = np.abs(pd - gd)
    for j, t in enumerate(thresholds):
        out[ROW_TP0 + j] = np.bincount(gl[same & (err < t)], minlength=num_classes)[:num_classes]
    return out


def rayiou_counts(pred: np.ndarray, gt: np.ndarray, origins: np.ndarray,
                  grid: VoxelGrid = OCC3D_GRID, thresholds: Sequence[float] = RAYIOU_THRESHOLDS,
                  directions: np.ndarray | None = None) -> np.ndarray:
    """The per-sample RayIoU record of one frame.

    Args:
        pred, gt: ``(X, Y, Z)`` integer labels 0..17 of ``grid`` (17 = free), ego frame.
        origins: ``(K, 3) float64`` ray origins in the same frame (:func:`select_ray_origins`).
        thresholds: depth tolerances in metres.
        directions: ``(R, 3)`` unit directions; default :func:`ray_directions` (14,040).

    Returns:
        ``(2 + T, 18) int64`` counts (see :func:`ray_counts_from_casts`); sum these over the set.
    """
    gt, pred = label_pair(gt, pred)
    for name, arr in (('pred', pred), ('gt', gt)):
        if arr.size and (arr.min() < 0 or arr.max() >= NUM_CLASSES):
            raise ValueError(f'{name} labels outside 0..{NUM_CLASSES - 1}')
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    if directions is None:
        directions = ray_directions()
    if len(origins) == 0:
        return np.zeros((ROW_TP0 + len(thresholds), NUM_CLASSES), dtype=np.int64)
    pl, pdist = cast_labels(pred, origins, directions, grid)
    gl, gdist = cast_labels(gt, origins, directions, grid)
    return ray_counts_from_casts(pl, pdist, gl, gdist, thresholds)


def sum_ray_counts(records: Iterable[ArrayLike], num_thresholds: int = len(RAYIOU_THRESHOLDS)) -> np.ndarray:
    """Sum per-sample ``(2 + T, 18)`` records (zeros for no records)."""
    return sum_records(records, (ROW_TP0 + num_thresholds, NUM_CLASSES), 'ray count record')


def _nanmean(v) -> float:
    v = np.asarray(v, dtype=np.float64)
    ok = ~np.isnan(v)
    return float(v[ok].mean()) if ok.any() else float('nan')


def rayiou_scores(counts: np.ndarray, thresholds: Sequence[float] = RAYIOU_THRESHOLDS,
                  class_names: Sequence[str] = OCC3D_CLASSES) -> dict:
    """RayIoU scores from summed counts.

    Returns a dict (fractions, NaN where a class has no rays in GT and prediction):

    * ``iou``: ``{threshold: {class_name: IoU}}`` for the 17 non-free classes;
    * ``rayiou``: ``{threshold: nanmean over the 17 classes}``; ``rayiou_15``: over the 15 classes;
    * ``mrayiou`` and ``mrayiou_15``: the means over the thresholds;
    * ``num_rays``: rays scored (GT not free).
    """
    counts = np.asarray(counts, dtype=np.int64)
    if counts.shape != (ROW_TP0 + len(thresholds), NUM_CLASSES):
        raise ValueError(f'counts shape {counts.shape} does not match {len(thresholds)} thresholds')
    n_gt = counts[ROW_GT].astype(np.float64)
    n_pred = counts[ROW_PRED].astype(np.float64)
    out = {'iou': {}, 'rayiou': {}, 'rayiou_15': {}}
    for j, t in enumerate(thresholds):
        tp = counts[ROW_TP0 + j].astype(np.float64)
        denom = n_gt + n_pred - tp
        iou = np.full(NUM_CLASSES, np.nan)
        ok = denom > 0
        iou[ok] = tp[ok] / denom[ok]
        key = float(t)
        out['iou'][key] = {class_names[c]: float(iou[c]) for c in MIOU17_CLASSES}
        out['rayiou'][key] = _nanmean(iou[list(MIOU17_CLASSES)])
        out['rayiou_15'][key] = _nanmean(iou[list(MIOU15_CLASSES)])
    out['mrayiou'] = float(np.mean(list(out['rayiou'].values())))
    out['mrayiou_15'] = float(np.mean(list(out['rayiou_15'].values())))
    out['num_rays'] = int(n_gt.sum())
    return out


def format_rayiou_table(scores: dict) -> str:
    """A plain-text table of :func:`rayiou_scores` output (percentages)."""
    ts = list(scores['rayiou'])

    def pct(v):
        return '   nan' if v != v else f'{100.0 * v:6.2f}'

    head = f'{"class":<22}' + ''.join(f'{"@" + (t if isinstance(t, str) else format(t, "g")) + "m":>8}'
                                      for t in ts)
    lines = ['RayIoU', head, '-' * len(head)]
    for name in scores['iou'][ts[0]]:
        lines.append(f'{name:<22}' + ''.join(f'{pct(scores["iou"][t][name]):>8}' for t in ts))
    lines.append('-' * len(head))
    lines.append(f'{"RayIoU (17)":<22}' + ''.join(f'{pct(scores["rayiou"][t]):>8}' for t in ts)
                 + f'   mRayIoU {pct(scores["mrayiou"])}')
    lines.append(f'{"RayIoU (15)":<22}' + ''.join(f'{pct(scores["rayiou_15"][t]):>8}' for t in ts)
                 + f'   mRayIoU {pct(scores["mrayiou_15"])}')
    lines.append(f'{"rays":<22}{scores["num_rays"]:>8d}')
    lines.append('RayIoU (17): mean over the 17 non-free classes, as SparseOcc publishes it [rayiou, mrayiou]; '
                 'RayIoU (15): the same per-class IoUs, others and other_flat left out of the mean '
                 '[rayiou_15, mrayiou_15]')
    return '\n'.join(lines)


def ray_origins_from_infos(infos: Iterable[dict], xy_limit: float = ORIGIN_XY_LIMIT,
                           max_origins: int = MAX_ORIGINS) -> dict:
    """RayIoU origins of every keyframe of a set of v2 info dicts.

    Args:
        infos: iterable of info dicts with ``token``, ``scene_name``, ``timestamp``, ``ego2global``
            ``(4, 4)`` and ``lidar_points['lidar2ego']`` ``(4, 4)``. Each scene's keyframes are
            ordered by timestamp; all keyframes of a scene present in ``infos`` are candidates.

    Returns:
        ``{token: (K, 3) float64 origins in that keyframe's ego frame}``.

    Raises:
        KeyError naming the token and the missing key; ValueError on a duplicate token.
    """
    checked = []
    seen = set()
    for i, info in enumerate(infos):
        tok = info.get('token', f'data_list[{i}]') if isinstance(info, dict) else f'data_list[{i}]'
        if not isinstance(info, dict):
            raise ValueError(f'info {tok}: not a dict')
        for key in ('token', 'scene_name', 'timestamp', 'ego2global', 'lidar_points'):
            if key not in info:
                raise KeyError(f'info {tok}: missing key {key!r} (needed for RayIoU origins)')
        if 'lidar2ego' not in info['lidar_points']:
            raise KeyError(f'info {tok}: missing key lidar_points.lidar2ego (needed for RayIoU origins)')
        if tok in seen:
            raise ValueError(f'duplicate token {tok!r} in infos')
        seen.add(tok)
        checked.append(info)
    out = {}
    for frames in group_by_scene(checked).values():
        e2g = np.stack([np.asarray(f['ego2global'], dtype=np.float64) for f in frames])
        l2e = np.stack([np.asarray(f['lidar_points']['lidar2ego'], dtype=np.float64) for f in frames])
        for k, f in enumerate(frames):
            out[f['token']] = select_ray_origins(e2g, l2e, k, xy_limit, max_origins)
    return out
