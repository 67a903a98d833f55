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
from shelfocc.core.selfcal import ViewMedians, per_view_median, rescaled_ends, surface_offsets, view_scales
from shelfocc.fileio.infos import Frame

if TYPE_CHECKING:
    from shelfocc.labelgen.labeler import SceneLabeler, ViewPoints

#: truncation of the tsdf pilots, ``mu = voxel + PILOT_MU_REL * range``: wide enough that the samples of a
#: relative depth noise up to ~7 % are not clipped much
PILOT_MU_REL = 0.15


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
    # the pilot fuses every pilot_stride-th ray; offsets are read at every other static end point that
    # is not grazing (an error e of the along-ray field is e / cos of depth there)
    pil = np.arange(0, len(ends), max(int(cal.pilot_stride), 1))
    off = np.flatnonzero(hit)[1::2]
    rng_off = np.linalg.norm(ends[off] - o32[ids[off]], axis=1)
    med_range, _ = per_view_median(rng_off, ids[off], n_views)
    del rng_off
    off = off[cos[off] >= cal.min_cos]
    id_p, id_q, hit_p = ids[pil], ids[off], hit[pil]
    ones_q = np.ones(len(off), np.float32)  # the along-ray field: unit cosines (see core/selfcal.py)
    # the image half (left or right of the optical axis) of each offset's pixel, for the split-half check
    x_axis = np.stack([v.cam2global[:3, 0] for v in flat_views]).astype(np.float32)
    r_q = ends[off] - o32[id_q]
    half = np.einsum('ij,ij->i', r_q, x_axis[id_q]) > 0
    del r_q
    medians = ViewMedians(id_q, n_views)
    total = np.ones(n_views)
    used = np.zeros(n_views, np.int64)
    reliable = np.ones(n_views, bool)
    # the end points of the pilot and of the offsets with each iteration's factors, o + f (p - o)
    e_p, e_q = np.empty((len(pil), 3), np.float32), np.empty((len(off), 3), np.float32)
    for it in range(int(cal.iterations)):
        f32 = total.astype(np.float32)
        rescaled_ends(o32, ids, ends, pil, f32, out=e_p)
        pilot = fuse_tsdf(origins, id_p, e_p, ggrid, is_hit=hit_p, mu_abs=vs, mu_rel=PILOT_MU_REL, free=False)
        rescaled_ends(o32, ids, ends, off, f32, out=e_q)
        q = surface_offsets(pilot, ggrid, origins, id_q, e_q, ones_q, mu_abs=vs, mu_rel=PILOT_MU_REL, min_cos=0.0)
        del pilot
        factors, used = view_scales(q, medians, n_views, min_rays=cal.min_rays, max_dev=cal.max_dev)
        if it == 0:  # a scale error of the image shows in both halves of it; one structure's error does not
            m2, n2 = ViewMedians(2 * id_q + half, 2 * n_views)(q)
            m2 = m2.reshape(n_views, 2)
            both = (n2.reshape(n_views, 2) >= cal.min_rays // 2).all(axis=1)
            reliable = both & (np.sign(m2[:, 0]) == np.sign(m2[:, 1]))
        total = total * factors
        # the images are calibrated against each other; their common scale stays the depth model's (from
        # forward motion it is barely observable, and left free it drifts)
        est = used >= cal.min_rays
        if est.any():
            total[est] /= np.exp(np.median(np.log(total[est])))
        total = np.clip(total, 1.0 - cal.max_dev, 1.0 + cal.max_dev)
    del e_p, e_q, pil, off, q
    # a factor that moves the image's median end point by less than half a voxel is below what the grid
    # resolves (and what the estimate's own biases reach): the image keeps its depths
    applied = (np.abs(total - 1.0) * np.nan_to_num(med_range) >= 0.5 * vs) & reliable
    total = np.where(applied, total, 1.0)
    for i, (v, f) in enumerate(zip(flat_views, total)):
        rays.scale_view(i, v, f)
    stats = dict(calib_s=round(time.perf_counter() - t0, 3), calib_images=int((used >= cal.min_rays).sum()),
                 calib_applied=int(applied.sum()), calib_scale_sd=round(float(np.std(total)), 5),
                 calib_scale_range=[round(float(total.min()), 4), round(float(total.max()), 4)])
    return stats, total
