"""Tracked accumulation of a moving object: poses, registration into its object frame, consensus, re-insertion.

A *track* is one object observed in several frames (its observations come from
:func:`shelfocc.core.tracking.associate`). Each observation is the object's points of one frame, in the
global frame of the sequence. This module

* gives each observation an initial object pose ``object2global``: the centroid of its points and the yaw
  of the track's heading (the velocity of a least-squares line through the neighbouring centroids;
  :func:`track_yaws`);
* refines every pose by ICP onto the observations registered before it, growing from the one with the most
  points (:func:`register_track`; yaw-only, coarse then fine, on voxel-downsampled points); an observation
  whose ICP does not converge is left out; the translations are then smoothed along the track, weighted by
  the observations' points (:func:`smooth_poses`);
* accumulates the registered points in the object frame and keeps the object voxels that at least
  ``min_support`` observations hit (:func:`consensus_model`): what one noisy frame alone puts there is
  not kept, what several frames saw from different sides is;
* places the model at the track's pose in any frame of its span (:func:`interpolate_pose` between the
  registered observations) and drops the points that frame's own cameras see through
  (:func:`depth_images`, :func:`seen_through`).

Frames: object frame x along the heading, z up, origin at the reference observation's centroid;
everything else global (metres, seconds). Pure numpy, no file I/O.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from shelfocc.core.geometry import invert_rigid
from shelfocc.core.tracking import icp


def yaw_pose(yaw: float, centroid: np.ndarray) -> np.ndarray:
    """``(4, 4) float64`` ``object2global`` of a rotation ``yaw`` (rad) about z and a translation ``(3,)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = np.asarray(centroid, np.float64)
    return m


def pose_yaw(object2global: np.ndarray) -> float:
    """The yaw (rad) of a ``(4, 4)`` pose rotating about z."""
    return float(np.arctan2(object2global[1, 0], object2global[0, 0]))


def track_yaws(times: np.ndarray, centroids: np.ndarray, min_speed: float, window: int = 2) -> np.ndarray:
    """Heading of a track at each of its observations.

    Args:
        times: ``(K,) float64`` seconds, increasing.
        centroids: ``(K, 3) float64`` global.
        min_speed: m/s; where the local horizontal velocity is slower, the heading of the whole track is
            used (and 0 where the whole track is slower too: a standing object needs no heading).
        window: observations on each side in the local least-squares velocity fit.

    Returns:
        ``(K,) float64`` yaw (rad) of the horizontal velocity.
    """
    t, c = np.asarray(times, np.float64), np.asarray(centroids, np.float64)
    if len(t) != len(c):
        raise ValueError(f'{len(t)} times for {len(c)} centroids')

    def velocity(sel: slice) -> np.ndarray:
        tt, cc = t[sel], c[sel, :2]
        if len(tt) < 2 or np.ptp(tt) <= 0:
            return np.zeros(2)
        tm = tt - tt.mean()
        return (tm[:, None] * (cc - cc.mean(0))).sum(0) / (tm ** 2).sum()
    whole = velocity(slice(None))
    default = float(np.arctan2(whole[1], whole[0])) if np.linalg.norm(whole) >= min_speed else 0.0
    out = np.full(len(t), default)
    for k in range(len(t)):
        v = velocity(slice(max(k - window, 0), k + window + 1))
        if np.linalg.norm(v) >= min_speed:
            out[k] = np.arctan2(v[1], v[0])
    return out


def downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """``(M, 3) float64`` centroids of the points of each occupied ``voxel``-sized cell of ``(N, 3)`` points."""
    p = np.asarray(points, np.float64)
    if len(p) == 0:
        return p.reshape(0, 3)
    c = np.floor(p / voxel).astype(np.int64)
    c -= c.min(0)
    dims = c.max(0) + 1
    # one int64 key per cell in the cells' lexicographic order (np.unique(axis=0)'s, by a 1-D sort)
    _, inv, cnt = np.unique((c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2], return_inverse=True,
                            return_counts=True)
    inv = inv.reshape(-1)
    out = np.zeros((len(cnt), 3))
    np.add.at(out, inv, p)
    return out / cnt[:, None]


@dataclass
class Registration:
    """Result of :func:`register_track` (arrays over the observations)."""
    object2global: list     #: per observation the refined ``(4, 4)`` pose (the initial one where ``ok`` is False)
    ok: np.ndarray          #: (K,) bool registered (the reference, and the observations whose ICP converged)
    reference: int          #: the observation the others were registered to
    rmse: np.ndarray        #: (K,) float64 ICP rmse (0 for the reference, inf where it failed)


def register_track(points: list, poses: list, voxel: float, max_dist: float, min_inliers: float,
                   max_shift: float, iterations: int = 30, coarse: float = 2.5) -> Registration:
    """Register the observations of a track into one object frame, growing from the one with the most points.

    The observations are taken in the order of their distance (in observations) from the reference; each is
    registered by ICP onto the union of those registered so far (neighbours share the sides they see), first
    with pairs up to ``coarse * max_dist`` apart (the initial centroids are biased by which sides a frame
    sees, by up to half the object), then up to ``max_dist`` (which decides whether it converged), then, where
    that converges too, up to ``max_dist / 2``: the points of sides only one of the two saw find partners
    less often (point-to-point ICP is pulled by them: on a car seen from behind, then from the front,
    a few decimetres along its length remain, under one Occ3D voxel).

    Args:
        points: per observation ``(N_k, 3)`` global points.
        poses: per observation the initial ``(4, 4)`` ``object2global`` (:func:`yaw_pose`).
        voxel: ICP runs on the voxel centroids of this size (:func:`downsample`).
        max_dist, min_inliers: of the fine pass of :func:`shelfocc.core.tracking.icp` (yaw-only).
        max_shift: a correction moving the observation's centroid by more than this (m) is a failure, as is
            a correction by more than 45 degrees of yaw.
        iterations: ICP iterations per pass at most.
        coarse: the coarse pass's pair distance, in ``max_dist``.

    Returns:
        :class:`Registration`; ``object2global[k]`` maps the observation's points into the reference's object
        frame by its inverse.
    """
    if len(points) != len(poses) or not points:
        raise ValueError(f'{len(points)} observations for {len(poses)} poses')
    ref = int(np.argmax([len(p) for p in points]))
    obj = [downsample(transform(invert_rigid(m), p), voxel) for p, m in zip(points, poses)]
    out = [np.asarray(m, np.float64).copy() for m in poses]
    ok = np.zeros(len(points), bool)
    rmse = np.full(len(points), np.inf)
    ok[ref], rmse[ref] = True, 0.0
    target = obj[ref]
    for k in sorted(range(len(points)), key=lambda j: (abs(j - ref), j)):
        if k == ref or len(obj[k]) < 3 or len(target) < 3:
            continue
        first = icp(obj[k], target, max_dist=coarse * max_dist, iterations=iterations, yaw_only=True,
                    min_inliers=min_inliers)
        res = icp(obj[k], target, init=first.transform, max_dist=max_dist, iterations=iterations, yaw_only=True,
                  min_inliers=min_inliers)
        fine = icp(obj[k], target, init=res.transform, max_dist=max_dist / 2, iterations=iterations,
                   yaw_only=True, min_inliers=min_inliers)
        if res.converged and fine.converged:   # the sides one of the two sees alone pull less at half the distance
            res = fine
        a = res.transform                                   # object frame of k -> the reference's object frame
        shift = np.linalg.norm(transform(a, obj[k].mean(0, keepdims=True))[0] - obj[k].mean(0))
        if res.converged and shift <= max_shift and abs(pose_yaw(a)) <= np.pi / 4:
            out[k] = out[k] @ invert_rigid(a)
            ok[k], rmse[k] = True, res.rmse
            target = downsample(np.concatenate([target, transform(a, obj[k])]), voxel)
    return Registration(object2global=out, ok=ok, reference=ref, rmse=rmse)


def smooth_poses(times: np.ndarray, poses: list, weights: np.ndarray, window: int = 2) -> list:
    """The registered poses of a track with their translations on a weighted least-squares line (constant
    velocity) through the ``window`` observations on each side: an observation of a few points (an object
    leaving the image) registers less surely than its neighbours, and its weight (its points) says so.

    Args:
        times: ``(K,) float64`` seconds, increasing.
        poses: per observation ``(4, 4)`` ``object2global``.
        weights: ``(K,)`` positive weights.
        window: observations on each side.

    Returns:
        per observation the ``(4, 4)`` pose, its rotation unchanged.
    """
    t = np.asarray(times, np.float64)
    w = np.asarray(weights, np.float64)
    c = np.stack([np.asarray(m, np.float64)[:3, 3] for m in poses])
    out = []
    for k in range(len(t)):
        sel = slice(max(k - window, 0), k + window + 1)
        tt, cc, ww = t[sel], c[sel], w[sel]
        tm = (ww * tt).sum() / ww.sum()
        cm = (ww[:, None] * cc).sum(0) / ww.sum()
        den = (ww * (tt - tm) ** 2).sum()
        vel = (ww[:, None] * (tt - tm)[:, None] * (cc - cm)).sum(0) / den if den > 0 else np.zeros(3)
        m = np.asarray(poses[k], np.float64).copy()
        m[:3, 3] = cm + vel * (t[k] - tm)
        out.append(m)
    return out


def consensus_model(points: list, labels: list, voxel: float, min_support: int) -> tuple:
    """The object accumulated over its observations, each already in the object frame.

    Object voxels of size ``voxel`` hit by at least ``min_support`` observations are kept. Of a kept voxel's
    ``n`` points from ``s`` observations every ``s``-th is kept (the density of one observation, so the
    accumulated object does not outvote the static map more than one frame's points would).

    Args:
        points: per observation ``(N_k, 3)`` object-frame points.
        labels: per observation ``(N_k,) uint8`` classes.
        voxel: object-frame voxel size (m).
        min_support: observations a voxel needs.

    Returns:
        ``(points (M, 3) float64, labels (M,) uint8, kept voxels, voxels)``.
    """
    if not points:
        return np.zeros((0, 3)), np.zeros(0, np.uint8), 0, 0
    p = np.concatenate([np.asarray(x, np.float64).reshape(-1, 3) for x in points])
    lab = np.concatenate([np.asarray(x, np.uint8) for x in labels])
    obs = np.repeat(np.arange(len(points)), [len(x) for x in points])
    if len(p) == 0:
        return p, lab, 0, 0
    _, key = np.unique(np.floor(p / voxel).astype(np.int64), axis=0, return_inverse=True)
    key = key.reshape(-1)
    n_key = int(key.max()) + 1
    pairs = np.unique(key * len(points) + obs)
    support = np.bincount(pairs // len(points), minlength=n_key)
    order = np.argsort(key, kind='stable')
    ks = key[order]
    first = np.searchsorted(ks, np.arange(n_key))
    rank = np.arange(len(ks)) - first[ks]
    keep_sorted = (support[ks] >= min_support) & (rank % np.maximum(support[ks], 1) == 0)
    keep = order[keep_sorted]
    return p[keep], lab[keep], int((support >= min_support).sum()), n_key


def interpolate_pose(t: float, times: np.ndarray, poses: list, extrapolate: float = 0.0) -> np.ndarray:
    """``(4, 4)`` pose at time ``t`` inside ``[times[0] - extrapolate, times[-1] + extrapolate]`` (increasing):
    linear in the translation and in the yaw (the shorter way round) between the neighbouring poses, and
    beyond the ends (up to ``extrapolate`` s) along the first or last segment (constant velocity)."""
    times = np.asarray(times, np.float64)
    if not times[0] - extrapolate - 1e-9 <= t <= times[-1] + extrapolate + 1e-9:
        raise ValueError(f'time {t} outside the track span [{times[0]}, {times[-1]}] (+- {extrapolate} s)')
    j = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1)) if len(times) > 1 else 0
    if len(times) == 1 or np.isclose(t, times[j]):
        return np.asarray(poses[j], np.float64).copy()
    i = j - 1
    w = (t - times[i]) / (times[j] - times[i])
    y0, y1 = pose_yaw(poses[i]), pose_yaw(poses[j])
    dy = (y1 - y0 + np.pi) % (2 * np.pi) - np.pi
    return yaw_pose(y0 + w * dy, (1 - w) * poses[i][:3, 3] + w * poses[j][:3, 3])


def transform(a2b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` points mapped by a ``(4, 4)`` transform."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    return p @ a2b[:3, :3].T + a2b[:3, 3]


def depth_images(cams: list) -> list:
    """Per camera the ``(H, W) float32`` z-depth of its observed ray ends (0 where the pixel has none: sky,
    no depth, a dropped edge), from the ray ends themselves.

    Args:
        cams: per camera ``(ends (N, 3) global, global2cam (4, 4), cam2img (3, 3), (H, W))``; the ends are the
            pixel-centre unprojections of the camera's depth map (points and the rays cut at ``max_depth``).
    """
    out = []
    for ends, g2c, k, (h, w) in cams:
        img = np.zeros((h, w), np.float32)
        cam = transform(g2c, ends)
        with np.errstate(divide='ignore', invalid='ignore'):
            u = np.floor(k[0, 0] * cam[:, 0] / cam[:, 2] + k[0, 1] * cam[:, 1] / cam[:, 2] + k[0, 2])
            v = np.floor(k[1, 1] * cam[:, 1] / cam[:, 2] + k[1, 2])
        ok = (cam[:, 2] > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        img[v[ok].astype(np.int64), u[ok].astype(np.int64)] = cam[ok, 2]
        out.append(img)
    return out


def seen_through(points: np.ndarray, cams: list, images: list, band_abs: float, band_rel: float,
                 moves: list | None = None) -> np.ndarray:
    """``(N,) bool`` points that some camera sees through: they project into a pixel with an observed depth
    and lie, along its ray, more than ``band_abs + band_rel * range`` in front of the observed end.

    Args:
        points: ``(N, 3)`` global.
        cams: as for :func:`depth_images` (the ends are not used).
        images: :func:`depth_images` of ``cams``.
        moves: per camera a ``(4, 4)`` global -> global motion of the points to where they were at that
            camera's time (an object that moves while the cameras fire in turn); None: the points as given.
    """
    p = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
    out = np.zeros(len(p), bool)
    if len(p) == 0 or not cams:
        return out
    g2c = np.stack([g if moves is None else g @ moves[i] for i, (_, g, _, _) in enumerate(cams)]).astype(np.float64)
    ks = np.stack([np.asarray(k, np.float64) for _, _, k, _ in cams])
    hw = np.array([hw for _, _, _, hw in cams], np.int64)
    stack = np.zeros((len(cams), int(hw[:, 0].max()), int(hw[:, 1].max())), np.float32)
    for i, img in enumerate(images):
        stack[i, :img.shape[0], :img.shape[1]] = img
    _seen_through(p, g2c, ks, stack, hw, float(band_abs), float(band_rel), out)
    return out


@nb.njit(parallel=True, cache=True)
def _seen_through(p, g2c, ks, imgs, hw, band_abs, band_rel, out):
    for i in nb.prange(p.shape[0]):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        for c in range(g2c.shape[0]):
            m = g2c[c]
            cx = m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + m[0, 3]
            cy = m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + m[1, 3]
            cz = m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + m[2, 3]
            if cz <= 1e-6:
                continue
            k = ks[c]
            u = np.floor(k[0, 0] * cx / cz + k[0, 1] * cy / cz + k[0, 2])
            v = np.floor(k[1, 1] * cy / cz + k[1, 2])
            if u < 0 or u >= hw[c, 1] or v < 0 or v >= hw[c, 0]:
                continue
            d = imgs[c, int(v), int(u)]
            if d <= 0:
                continue
            rng = np.sqrt(cx * cx + cy * cy + cz * cz)
            r_obs = d * (rng / cz)                                   # the observed end's range on this ray
            if rng < r_obs - (band_abs + band_rel * r_obs):
                out[i] = True
                break
