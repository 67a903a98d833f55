"""The label engine's tracked accumulation of moving objects (``TrackingConfig``, issue 9 part 3).

Runs once per sequence after the static fusion, on the dynamic-class points still per frame (the moving
objects where the motion split ran, every dynamic-class object where it did not):

1. each frame's objects (:func:`~shelfocc.labelgen.motion.frame_instances`; masks of one object seen by
   two cameras, which share a voxel, are one object) become detections: centroid, class group, time;
2. :func:`shelfocc.core.tracking.associate` links them into tracks (gated Hungarian matching on a
   constant-velocity prediction); ambiguous matches stay per frame;
3. each track of at least ``min_frames`` observations is registered into its object frame and accumulated
   with its own consensus filter (:mod:`shelfocc.core.objects`); observations whose registration fails stay
   per frame;
4. the accumulated object replaces the track's per-frame points in every frame of its span (also where
   the object was not detected: an occlusion), at the track's pose, less what that frame's own cameras see
   through;
5. with ``camera_times`` each observation is placed at its cameras' time and the object is put back at the
   keyframe's time, the frame's own points of it moved there along the track (the cameras fire tens of
   milliseconds before or after the keyframe while the object moves).

Everything not tracked keeps the paper's per-frame handling. The counts go to the log and the frame stats.
"""
from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.core import objects
from shelfocc.core.geometry import invert_rigid
from shelfocc.core.tracking import Detection, associate
from shelfocc.fileio.infos import Frame
from shelfocc.labelgen.motion import class_group_table, frame_cameras, frame_instances, frame_times

if TYPE_CHECKING:
    from shelfocc.labelgen.labeler import SceneLabeler

logger = logging.getLogger(__name__)


def _merge_views(inst: np.ndarray, flat: np.ndarray, view: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Instances of one frame joined where two views' instances share a global voxel (an object across a
    camera border); ``(instance (N,) int64 0..M-1 or -1, M)``."""
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    ok = inst >= 0
    if ok.any():
        # the sorted unique (voxel, instance, view) triples, as one int64 key each (a 1-D sort: ~10x faster
        # than np.unique(axis=0) on the stacked rows, the same order)
        f, i, v = flat[ok].astype(np.int64), inst[ok].astype(np.int64), view[ok].astype(np.int64)
        n_i, n_v = int(i.max()) + 1, int(v.max()) + 1
        key = np.unique((f * n_i + i) * n_v + v)
        tf, ti, tv = key // (n_i * n_v), (key // n_v) % n_i, key % n_v
        same = (tf[1:] == tf[:-1]) & (tv[1:] != tv[:-1])
        for a, b in zip(ti[:-1][same], ti[1:][same]):
            ra, rb = find(int(a)), find(int(b))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(i) for i in range(n)], np.int64)
    uniq, new = np.unique(roots, return_inverse=True)
    return np.where(ok, new.reshape(-1)[np.maximum(inst, 0)], -1), len(uniq)


def _observations(labeler: SceneLabeler, frames: Sequence[Frame], views: list) -> tuple:
    """Per frame: the detections and, parallel to them, ``(points (N, 3), labels (N,), [(view, point
    indices)])`` of each object; plus the numbers of objects too small to track and of objects of the classes
    not tracked."""
    tc, cset = labeler.cfg.tracking, labeler.classes
    ggrid = labeler.scene_grid(frames)
    group = class_group_table(labeler.cfg.motion.class_groups, cset)
    rigid = np.zeros(256, bool)
    rigid[[cset.names.index(c) for c in tc.classes if c in cset.names]] = True
    times = frame_times(frames)
    dets, obs, small, other = [], [], 0, 0
    for t, fviews in zip(times, views):
        idx, flat, inst, n, _ = frame_instances(fviews, ggrid, labeler.cfg.motion.instance_maps)
        view = np.repeat(np.arange(len(fviews)), [len(d) for d in idx])
        offsets = np.array([v.time_offset for v in fviews], np.float64)
        inst, n = _merge_views(inst, flat, view, n)
        pts = np.concatenate([v.points[d] for v, d in zip(fviews, idx)]) if idx else np.zeros((0, 3), np.float32)
        lab = np.concatenate([v.labels[d] for v, d in zip(fviews, idx)]) if idx else np.zeros(0, np.uint8)
        point = np.concatenate(idx) if idx else np.zeros(0, np.int64)
        fd, fo = [], []
        for i in range(n):
            sel = np.flatnonzero(inst == i)
            if len(sel) < tc.min_points:
                small += 1
                continue
            major = int(np.bincount(lab[sel]).argmax())
            if not rigid[major]:  # not a tracked class: per frame
                other += 1
                continue
            g = int(group[major])
            # the object as the cameras saw it: at the mean of their times (tc.camera_times), or the keyframe's
            t_obs = t + float(offsets[view[sel]].mean()) if tc.camera_times else t
            fd.append(Detection(t_obs, pts[sel].astype(np.float64).mean(0), g))
            fo.append((pts[sel], lab[sel], [(int(vi), point[sel][view[sel] == vi]) for vi in np.unique(view[sel])]))
        dets.append(fd)
        obs.append(fo)
    return dets, obs, small, other


def track_objects(labeler: SceneLabeler, frames: Sequence[Frame], views: list) -> tuple[dict, list | None]:
    """Track, accumulate and re-insert the moving objects of ``frames`` (module docstring).

    Marks the per-frame points that a track replaces (``ViewPoints.tracked``, in place) and returns
    ``(stats, per frame (points (M, 3) float32 global, labels (M,) uint8) of the re-inserted objects)``;
    ``({}, None)`` when tracking is off or there is a single frame.
    """
    cfg = labeler.cfg
    tc = cfg.tracking
    if not (tc.enabled and cfg.dynamic.enabled) or len(frames) < 2:
        return {}, None
    t_start = time.perf_counter()
    dets, obs, small, other = _observations(labeler, frames, views)
    ids, amb = associate(dets, gate_abs=tc.gate_abs, gate_rel=tc.gate_rel, max_gap=tc.max_gap_s,
                         max_speed=tc.max_speed, ambiguity=tc.ambiguity_m)
    tracks: dict[int, list] = {}
    for fi, (fid, famb) in enumerate(zip(ids, amb)):
        for k, (tid, a) in enumerate(zip(fid, famb)):
            tracks.setdefault(tid, []).append((fi, k, a))
    times = frame_times(frames)
    st = dict(tracking_objects=sum(len(d) for d in dets), tracking_small=small, tracking_other_class=other,
              tracking_tracks=len(tracks),
              tracking_short=0, tracking_ambiguous=0, tracking_icp_tried=0, tracking_icp_converged=0,
              tracking_failed=0, tracking_accumulated=0, tracking_observations=0, tracking_points=0,
              tracking_clipped=0, tracking_points_to_key_time=0)
    extra: list[list] = [[] for _ in frames]
    cams: dict[int, tuple] = {}
    shifts = []  # (view, point indices, transform): own points of tracked objects moved to the keyframe time
    reach = max((abs(v.time_offset) for fv in views for v in fv), default=0.0) if tc.camera_times else 0.0
    for members in tracks.values():
        use = [(fi, k) for fi, k, a in members if not a]
        st['tracking_ambiguous'] += len(members) - len(use)
        if len(use) < tc.min_frames:
            st['tracking_short'] += 1
            continue
        pts = [obs[fi][k][0] for fi, k in use]
        cent = np.stack([d.centroid for d in (dets[fi][k] for fi, k in use)])
        t_use = np.array([dets[fi][k].time for fi, k in use])
        yaws = objects.track_yaws(t_use, cent, tc.min_speed)
        poses = [objects.yaw_pose(y, c) for y, c in zip(yaws, cent)]
        if tc.icp:
            reg = objects.register_track(pts, poses, tc.voxel, tc.icp_max_dist, tc.icp_min_inliers, tc.icp_max_shift)
            st['tracking_icp_tried'] += len(use) - 1
            st['tracking_icp_converged'] += int(reg.ok.sum()) - 1
            st['tracking_failed'] += int((~reg.ok).sum())
        else:
            reg = objects.Registration(object2global=poses, ok=np.ones(len(use), bool), reference=0,
                                       rmse=np.zeros(len(use)))
        good = [j for j in range(len(use)) if reg.ok[j]]
        if len(good) < tc.min_frames:
            st['tracking_short'] += 1
            continue
        o2g = [reg.object2global[j] for j in good]
        t_good = t_use[good]
        if tc.smooth_window:
            o2g = objects.smooth_poses(t_good, o2g,
                                       np.array([len(pts[j]) for j in good], np.float64), int(tc.smooth_window))
        model, mlab, _, _ = objects.consensus_model(
            [objects.transform(invert_rigid(m), pts[j]) for m, j in zip(o2g, good)],
            [obs[use[j][0]][use[j][1]][1] for j in good], tc.voxel, tc.min_support)
        if len(model) == 0:
            st['tracking_short'] += 1
            continue
        st['tracking_accumulated'] += 1
        st['tracking_observations'] += len(good)
        gframes = [use[j][0] for j in good]
        for j in ([] if tc.keep_own else good):             # the model replaces these frames' own points
            fi, k = use[j]
            for vi, pidx in obs[fi][k][2]:
                v = views[fi][vi]
                if v.tracked is None:
                    v.tracked = np.zeros(len(v.points), bool)
                v.tracked[pidx] = True
        for j in (good if tc.keep_own and tc.camera_times else []):  # own points kept: to the keyframe time
            fi, k = use[j]
            at_key = objects.interpolate_pose(times[fi], t_good, o2g, reach)
            for vi, pidx in obs[fi][k][2]:
                t_cam = times[fi] + views[fi][vi].time_offset
                if t_cam != times[fi]:
                    shifts.append((views[fi][vi], pidx,
                                   at_key @ invert_rigid(objects.interpolate_pose(t_cam, t_good, o2g, reach))))
        fallback = {fi for fi, _, a in members if a} | {use[j][0] for j in range(len(use)) if not reg.ok[j]}
        for fi in range(gframes[0], gframes[-1] + 1):
            if fi in fallback:                              # its own points stay per frame
                continue
            at_key = objects.interpolate_pose(times[fi], t_good, o2g, reach)
            g = objects.transform(at_key, model)
            if fi not in cams:
                c = frame_cameras(views[fi])
                cams[fi] = (c, objects.depth_images(c))
            # each camera tests the object where it was at that camera's time
            moves = [objects.interpolate_pose(times[fi] + v.time_offset, t_good, o2g, reach) @ invert_rigid(at_key)
                     for v in views[fi]] if tc.camera_times else None
            drop = objects.seen_through(g, *cams[fi], tc.clip_band, 0.0, moves)
            st['tracking_clipped'] += int(drop.sum())
            st['tracking_points'] += int((~drop).sum())
            extra[fi].append((g[~drop].astype(np.float32), mlab[~drop]))
    for v, pidx, m in shifts:  # after every frame's clipping, which reads the points where the cameras saw them
        v.points[pidx] = objects.transform(m, v.points[pidx]).astype(np.float32)
        st['tracking_points_to_key_time'] += len(pidx)
    out = []
    for e in extra:
        out.append((np.concatenate([p for p, _ in e]), np.concatenate([lb for _, lb in e])) if e
                   else (np.zeros((0, 3), np.float32), np.zeros(0, np.uint8)))
    st['tracking_s'] = round(time.perf_counter() - t_start, 3)
    logger.info('tracking of %s: %d objects in %d tracks, %d accumulated (%d observations; %d of %d ICP '
                'converged), %d short, %d ambiguous and %d failed observations per frame; %d points re-inserted, '
                '%d seen through', frames[0].scene_name, st['tracking_objects'], st['tracking_tracks'],
                st['tracking_accumulated'], st['tracking_observations'], st['tracking_icp_converged'],
                st['tracking_icp_tried'], st['tracking_short'], st['tracking_ambiguous'], st['tracking_failed'],
                st['tracking_points'], st['tracking_clipped'])
    return st, out
