"""Step 3b of the label engine: the per-image depth self-calibration (``CalibrationConfig``).

The orchestration of :mod:`shelfocc.core.selfcal` for ``SceneLabeler.calibrate_depth``: a pilot truncated
signed distance of every ``pilot_stride``-th ray, the offsets of the images' end points to its surface, one
factor per image, iterated; the factors are applied to the views and to the scene group's rays
(:class:`~shelfocc.labelgen.static_rays.StaticRays`, kept for the static fusion that follows).
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.core.raycast.tsdf import fuse_tsdf
from shelfocc.core.selfcal import (
    ViewMedians,
    mean_field,
    per_view_median,
    ray_ranges_and_sides,
    rescaled_ends,
    surface_offsets,
    view_scales,
)
from shelfocc.fileio.infos import Frame

if TYPE_CHECKING:
    from shelfocc.labelgen.labeler import SceneLabeler, ViewPoints

#: truncation of the tsdf pilots, ``mu = voxel + PILOT_MU_REL * range``: wide enough that the samples of a
#: relative depth noise up to ~7 % are not clipped much
PILOT_MU_REL = 0.15
#: rays of a per-ray computation evaluated together (bounds the temporaries: ~16 B per ray of the chunk)
_CHUNK = 1 << 22


def calibrate_views(labeler: SceneLabeler, frames: Sequence[Frame], views: list[list[ViewPoints]]
                    ) -> tuple[dict, np.ndarray]:
    """``SceneLabeler.calibrate_depth`` (see there): ``(stats, factors (V,) float64)``; ``views`` and the
    labeler's rays of them are scaled in place."""
    cal = labeler.cfg.calibration
    flat_views = [v for fv in views for v in fv]
    if not cal.depth_scale or not flat_views:
        return {}, np.ones(len(flat_views))
    t0 = time.perf_counter()
    ggrid = labeler.scene_grid(frames)
    origins = np.stack([v.origin for v in flat_views])
    o32 = origins.astype(np.float32)
    vs = ggrid.voxel_size
    n_views = len(flat_views)
    rays = labeler.static_rays(flat_views, keep=True)
    ends, ids, hit, cos = rays.ends, rays.ids, rays.hit, rays.cos
    mc = labeler.cfg.motion
    if mc.enabled and labeler.cfg.dynamic.enabled and not mc.calibrate_on_objects:
        # the objects the motion split fused are surfaces judged stationary, not known to be: the consensus
        # that scales the depths comes from the static classes alone
        hit = hit & rays.end_of_class(flat_views, ~labeler.dyn_lut)
    # the pilot fuses every pilot_stride-th ray; offsets are read at every other static end point that
    # is not grazing (an error e of the along-ray field is e / cos of depth there)
    # (strides of maps above ``inputs.pilot_reference_rays`` rays per image grow with them: SceneLabeler.pilot_stride)
    more = labeler.pilot_stride(1, len(ends), n_views)
    pil = np.arange(0, len(ends), max(int(cal.pilot_stride), 1) * more,
                    dtype=np.int32 if len(ends) < 2**31 else np.int64)
    off = _every_kth_hit(hit, 2 * more)
    # the image half (left or right of the optical axis) of each offset's pixel, for the split-half check
    x_axis = np.stack([v.cam2global[:3, 0] for v in flat_views]).astype(np.float32)
    rng_off, half = ray_ranges_and_sides(o32, ids, ends, off, x_axis)
    med_range, _ = per_view_median(rng_off, ids[off], n_views)
    del rng_off
    graze = cos[off] >= cal.min_cos
    off, half = off[graze], half[graze]
    del graze
    id_p, id_q, hit_p = ids[pil], ids[off], hit[pil]
    ones_q = np.ones(min(len(off), _CHUNK), np.float32)  # the along-ray field: unit cosines (core/selfcal.py)
    medians = ViewMedians(id_q, n_views)
    total = np.ones(n_views)
    used = np.zeros(n_views, np.int64)
    reliable = np.ones(n_views, bool)
    # the end points of the pilot and of the offsets with each iteration's factors, o + f (p - o)
    e_p, e_q = np.empty((len(pil), 3), np.float32), np.empty((min(len(off), _CHUNK), 3), np.float32)
    q = np.empty(len(off), np.float32)
    moves = []  # per round, the largest move of an image's median end point (voxels): is it converging?
    for it in range(int(cal.iterations)):
        f32 = total.astype(np.float32)
        rescaled_ends(o32, ids, ends, pil, f32, out=e_p)
        pilot = mean_field(fuse_tsdf(origins, id_p, e_p, ggrid, is_hit=hit_p, mu_abs=vs, mu_rel=PILOT_MU_REL,
                                     free=False), ggrid)  # formed once, read a chunk at a time
        for a in range(0, len(off), _CHUNK):  # the offsets a chunk at a time (each one its own)
            n = min(_CHUNK, len(off) - a)
            rescaled_ends(o32, ids, ends, off[a:a + n], f32, out=e_q[:n])
            q[a:a + n] = surface_offsets(pilot, ggrid, origins, id_q[a:a + n], e_q[:n], ones_q[:n], mu_abs=vs,
                                         mu_rel=PILOT_MU_REL, min_cos=0.0)
        del pilot
        factors, used = view_scales(q, medians, n_views, min_rays=cal.min_rays, max_dev=cal.max_dev)
        if it == 0:  # a scale error of the image shows in both halves of it; one structure's error does not
            # per half, the ids stay in view order (no sort); column 0: left of the axis, 1: right
            m2, n2 = (np.stack(a, axis=1) for a in zip(*(ViewMedians(id_q[h], n_views)(q[h]) for h in (~half, half))))
            both = (n2 >= cal.min_rays // 2).all(axis=1)
            reliable = both & (np.sign(m2[:, 0]) == np.sign(m2[:, 1]))
        before = total
        total = total * factors
        # the images are calibrated against each other; their common scale stays the depth model's (from
        # forward motion it is barely observable, and left free it drifts)
        est = used >= cal.min_rays
        if est.any():
            total[est] /= np.exp(np.median(np.log(total[est])))
        total = np.clip(total, 1.0 - cal.max_dev, 1.0 + cal.max_dev)
        moves.append(float(np.max(np.abs(total - before) * np.nan_to_num(med_range), initial=0.0)) / vs)
    del e_p, e_q, pil, off, q
    # a factor that moves the image's median end point by less than half a voxel is below what the grid
    # resolves (and what the estimate's own biases reach): the image keeps its depths
    applied = (np.abs(total - 1.0) * np.nan_to_num(med_range) >= 0.5 * vs) & reliable
    total = np.where(applied, total, 1.0)
    for i, (v, f) in enumerate(zip(flat_views, total)):
        rays.scale_view(i, v, f)
    stats = dict(calib_s=round(time.perf_counter() - t0, 3), calib_images=int((used >= cal.min_rays).sum()),
                 calib_applied=int(applied.sum()), calib_scale_sd=round(float(np.std(total)), 5),
                 calib_scale_range=[round(float(total.min()), 4), round(float(total.max()), 4)],
                 calib_round_moves=[round(m, 3) for m in moves])
    return stats, total


def _every_kth_hit(hit: np.ndarray, k: int = 2) -> np.ndarray:
    """``(K,)`` the indices of the k-th, 2k-th, ... True of ``hit``: ``np.flatnonzero(hit)[k - 1::k]``, without
    the index of every hit at once, and int32 where they fit (int64 otherwise)."""
    dtype = np.int32 if len(hit) < 2**31 else np.int64
    k = max(int(k), 1)
    parts, seen = [], 0
    for a in range(0, len(hit), _CHUNK):
        nz = np.flatnonzero(hit[a:a + _CHUNK])
        parts.append((nz[(k - 1 - seen) % k::k] + a).astype(dtype))  # ordinals seen + i = k - 1 (mod k)
        seen += len(nz)
    return np.concatenate(parts) if parts else np.zeros(0, dtype)
