"""The label engine's motion-aware split (``MotionConfig``): stationary dynamic-class objects join the static map.

Adapter between :class:`~shelfocc.labelgen.labeler.SceneLabeler`'s views and the pure evidence of
:mod:`shelfocc.core.motion`. Runs once per sequence before the depth self-calibration, so a parked car's
points take part in what the static points do (ray counts, sub-voxel evidence, front test, density floor;
the calibration only with ``motion.calibrate_on_objects``).
"""
from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.core import fusion, objects
from shelfocc.core.classes import ClassSet, class_ids
from shelfocc.core.geometry import invert_rigid
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.motion import frame_votes, instance_evidence, stationary_instances, voxel_components
from shelfocc.core.raycast import count_ray_traversals
from shelfocc.fileio.infos import Frame

if TYPE_CHECKING:
    from shelfocc.labelgen.labeler import SceneLabeler

logger = logging.getLogger(__name__)


def class_group_table(class_groups: Sequence, cset: ClassSet) -> np.ndarray:
    """``(256,) int64`` class id -> its group (the group's first class id; a class in no group is its own)."""
    group = np.arange(256, dtype=np.int64)
    for g in class_groups:
        ids = class_ids(g, cset)
        group[ids] = ids[0]
    return group


def frame_times(frames: Sequence[Frame]) -> np.ndarray:
    """``(F,) float64`` seconds of each frame since the first (timestamps in microseconds)."""
    return np.array([(f.timestamp - frames[0].timestamp) * 1e-6 for f in frames])


def lattice_rays(flat_views: list) -> tuple:
    """The ``dynamic.ray_stride`` lattice rays of every view: ``(origins (V, 3) float64, ids (R,) int32,
    ends (R, 3) float32, end is a hit (R,) bool, grazing bands (R,) float32)``; the rays cut at
    ``max_depth`` end without a hit."""
    origins = np.stack([v.origin for v in flat_views]).astype(np.float64)
    ends, ids, hit, bands = [], [], [], []
    for i, v in enumerate(flat_views):
        e = np.concatenate([v.points[v.strided], v.carve[v.carve_strided]])
        n_p, n_c = int(v.strided.sum()), int(v.carve_strided.sum())
        ends.append(e)
        ids.append(np.full(n_p + n_c, i, np.int32))
        hit.append(np.concatenate([np.ones(n_p, bool), np.zeros(n_c, bool)]))
        bands.append(np.concatenate([v.band[v.strided], np.zeros(n_c, np.float32)]))
    return origins, np.concatenate(ids), np.concatenate(ends), np.concatenate(hit), np.concatenate(bands)


def frame_cameras(fviews: list) -> list:
    """A frame's cameras as :func:`shelfocc.core.objects.depth_images` takes them: per view ``(its ray ends
    (points and the rays cut at max_depth), global2cam, cam2img, (H, W))``."""
    return [(np.concatenate([v.points, v.carve]), invert_rigid(v.cam2global), v.cam2img, tuple(v.hw))
            for v in fviews]


def seen_free(fviews: list, points: np.ndarray, band_abs: float, band_rel: float) -> np.ndarray:
    """``(N,) bool`` the global ``points`` that one of the frame's cameras sees through by more than
    ``band_abs + band_rel * range`` (:func:`shelfocc.core.objects.seen_through`)."""
    if len(points) == 0:
        return np.zeros(0, bool)
    cams = frame_cameras(fviews)
    return objects.seen_through(points, cams, objects.depth_images(cams), band_abs, band_rel)


def frame_instances(fviews: list, ggrid: VoxelGrid, use_maps: bool) -> tuple:
    """The dynamic-class instances of one frame.

    Returns ``(per-view index arrays of the dynamic points, flat (N,) global voxel, instance (N,) int64
    local ids 0..I-1 (-1: outside the grid), I, number of instances from instance maps)``. A point with an
    instance id (the segmenter's mask, where the view has a map and ``use_maps``) belongs to its mask's
    instance, per view; the rest form 26-connected components of the voxels of each class (per frame: a
    car passing a parked van is two objects where their classes differ)."""
    idx, flats, inst_ids = [], [], []
    for vi, v in enumerate(fviews):
        d = np.flatnonzero(v.dynamic)
        idx.append(d)
        flats.append(fusion.flat_voxel_index(v.points[d], ggrid))
        ids = np.zeros(len(d), np.int64)
        if use_maps and v.instance is not None:
            raw = v.instance[d].astype(np.int64)
            ids = np.where(raw > 0, (vi << 16) | raw, 0)
        inst_ids.append(ids)
    flat = np.concatenate(flats) if flats else np.zeros(0, np.int64)
    raw = np.concatenate(inst_ids) if inst_ids else np.zeros(0, np.int64)
    inst = np.full(len(flat), -1, np.int64)
    inside = flat >= 0
    from_map = inside & (raw > 0)
    n_map = 0
    if from_map.any():
        _, inst[from_map] = np.unique(raw[from_map], return_inverse=True)
        n_map = int(inst[from_map].max()) + 1
    rest = inside & ~from_map
    n = n_map
    if rest.any():
        labels = np.concatenate([v.labels[d] for v, d in zip(fviews, idx)])
        for c in np.unique(labels[rest]):
            sel = rest & (labels == c)
            keys, inv = np.unique(flat[sel], return_inverse=True)
            comp = voxel_components(keys, ggrid.shape)
            inst[sel] = n + comp[inv]
            n += int(comp.max()) + 1
    return idx, flat, inst, n, n_map


def split_motion(labeler: SceneLabeler, frames: Sequence[Frame], views: list) -> dict:
    """Mark the points of the stationary dynamic-class objects of ``frames`` static, in place
    (``ViewPoints.dynamic``), and return the stats of the split (also logged).

    ``labeler.stationary_oracle`` (diagnostics; None in every label run): when set, it is called as
    ``oracle(frames, global grid, flat (N,) int64, instance (N,) int64, frame (N,) int64, I)`` with the
    dynamic-class points of the instances (their global-grid voxel, instance ``0..I-1`` and frame index) and
    returns the ``(I,) bool`` stationary instances in place of the evidence's decisions
    (``benchmarks/bench_real_dynamic.py`` decides from the annotated boxes:
    :mod:`shelfocc.robustness.motion_oracle`); ``motion_oracle_agrees`` counts the instances both decide alike."""
    cfg = labeler.cfg
    mc, cf = cfg.motion, cfg.conf_filter
    if not (mc.enabled and cfg.dynamic.enabled) or len(frames) < 2:
        return {}
    t0 = time.perf_counter()
    flat_views = [v for fv in views for v in fv]
    ggrid = labeler.scene_grid(frames)
    per_frame, flats, insts, frame_of, strided, labels = [], [], [], [], [], []
    n_inst = n_map = 0
    for fi, fviews in enumerate(views):
        idx, flat, inst, n, nm = frame_instances(fviews, ggrid, mc.instance_maps)
        per_frame.append((idx, len(flat)))
        flats.append(flat)
        insts.append(np.where(inst >= 0, inst + n_inst, -1))
        frame_of.append(np.full(len(flat), fi, np.int64))
        strided.append(np.concatenate([v.strided[d] for v, d in zip(fviews, idx)]) if idx else np.zeros(0, bool))
        labels.append(np.concatenate([v.labels[d] for v, d in zip(fviews, idx)]) if idx else np.zeros(0, np.uint8))
        n_inst += n
        n_map += nm
    stats = dict(motion_instances=n_inst, motion_instances_from_maps=n_map)
    if n_inst == 0:
        return dict(stats, motion_stationary=0, motion_points_static=0, motion_s=round(time.perf_counter() - t0, 3))
    origins, ids, ends, hit, bands = lattice_rays(flat_views)
    flat, inst = np.concatenate(flats), np.concatenate(insts)
    group = class_group_table(mc.class_groups, labeler.classes)
    sel = inst >= 0  # points outside the scene grid belong to no instance and stay per frame
    args = (flat[sel], inst[sel], np.concatenate(frame_of)[sel], np.concatenate(strided)[sel])
    kw = dict(labels=group[np.concatenate(labels)[sel]], frame_times=frame_times(frames), min_gap=mc.min_gap_s)
    if mc.vote == 'frames':  # each frame's passes at the objects' voxels
        voxels = np.unique(args[0])
        # the rays come view by view and the views frame by frame: each frame's rays are one slice
        view_frame = np.concatenate([np.full(len(fv), fi, np.int64) for fi, fv in enumerate(views)])
        bounds = np.searchsorted(view_frame[ids], np.arange(len(views) + 1))
        frame_passes = np.zeros((len(voxels), len(views)), np.int32)
        buf = (np.zeros(ggrid.shape, np.int32), np.zeros(ggrid.shape, np.int32))
        for fi in range(len(views)):
            r = slice(bounds[fi], bounds[fi + 1])
            buf[0].fill(0)
            buf[1].fill(0)
            count_ray_traversals(origins, ids[r], ends[r], ggrid, end_is_hit=hit[r], band_abs=cf.band_abs,
                                 band_rel=cf.band_rel, ray_band=bands[r], out=buf)
            frame_passes[:, fi] = buf[0].reshape(-1)[voxels]
        del buf, ends, ids, hit, bands
        ev = frame_votes(*args, frame_passes, voxels, n_inst, min_share=mc.min_evidence, **kw)
    else:
        passes, _ = count_ray_traversals(origins, ids, ends, ggrid, end_is_hit=hit, band_abs=cf.band_abs,
                                         band_rel=cf.band_rel, ray_band=bands)
        del ends, ids, hit, bands
        ev = instance_evidence(*args, passes.reshape(-1), n_inst, **kw)
        del passes
    stationary = stationary_instances(ev, mc.min_score, mc.min_evidence, mc.min_frames)
    if labeler.stationary_oracle is not None:  # diagnostics: the decisions from elsewhere (annotations)
        decided = np.asarray(labeler.stationary_oracle(frames, ggrid, flat[sel], inst[sel],
                                                       np.concatenate(frame_of)[sel], n_inst), bool)
        if decided.shape != (n_inst,):
            raise ValueError(f'stationary_oracle: need ({n_inst},) bool, got {decided.shape}')
        stats['motion_oracle_agrees'] = int((decided == stationary).sum())
        stationary = decided
    point_static = (inst >= 0) & stationary[np.maximum(inst, 0)]
    start = 0
    for fviews, (idx, n) in zip(views, per_frame):
        sel = point_static[start:start + n]
        off = 0
        for v, d in zip(fviews, idx):
            v.dynamic[d[sel[off:off + len(d)]]] = False
            off += len(d)
        start += n
    undecided = ~stationary & ((ev.evidence < mc.min_evidence) | (ev.other_frames < mc.min_frames))
    stats.update(motion_stationary=int(stationary.sum()), motion_undecided=int(undecided.sum()),
                 motion_points_static=int(point_static.sum()), motion_points_dynamic=int((~point_static).sum()),
                 motion_s=round(time.perf_counter() - t0, 3))
    logger.info('motion split of %s: %d of %d dynamic-class objects stationary (%d points to the static map), '
                '%d without enough evidence', frames[0].scene_name, stats['motion_stationary'], n_inst,
                stats['motion_points_static'], stats['motion_undecided'])
    return stats


def fused_objects(labeler: SceneLabeler, sp: np.ndarray, sl: np.ndarray, views: list, stats: dict) -> tuple:
    """``motion.frame_clip``: the static points of dynamic classes (the objects the split fused with the
    static map) taken out of the static points ``sp``, ``sl``, with per frame of ``views`` the ``(M,) bool`` of
    them its cameras see through beyond the static filter's band: ``(static points, labels, (points, labels)
    or None, [clip per frame] or None)``; the counts go to ``stats``."""
    cfg = labeler.cfg
    if not (cfg.motion.enabled and cfg.motion.frame_clip and cfg.dynamic.enabled) or len(views) < 2:
        return sp, sl, None, None
    dyn = labeler.dyn_lut[sl]
    if not dyn.any():
        return sp, sl, None, None
    t0 = time.perf_counter()
    fused = (sp[dyn], sl[dyn])
    clips = [seen_free(fv, fused[0], cfg.conf_filter.band_abs, labeler.band_rel) for fv in views]
    stats.update(motion_fused_points=int(len(fused[0])),
                 motion_clipped_mean=int(round(float(np.mean([c.sum() for c in clips])))),
                 motion_clip_s=round(time.perf_counter() - t0, 3))
    return sp[~dyn], sl[~dyn], fused, clips
