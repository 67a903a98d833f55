"""A label-quality estimate without ground truth: cross-frame consistency of labels with the caches.

Hold-out design: the labels of keyframe ``t`` (ego frame of ``t``) are compared only with the cached
depth and semantics of *other* keyframes ``t' = t + o`` (``o`` in :attr:`QualityConfig.frame_offsets`,
never 0), moved into grid ``t`` by the poses (:func:`~shelfocc.core.geometry.cam2grid`). Frame
``t``'s own views are never used: labels that copy their inputs (naive per-frame fusion) would be
rewarded there for reproducing the input noise. (Variants that aggregate over time did see the
other frames' views, as one of many observations of each surface.)

**score** (``voxel_miou15``): the held-out views' sampled pixels are cast as rays into grid ``t``
(:func:`heldout_voxels`, :func:`~shelfocc.core.raycast.counting.count_ray_traversals`, band
``tol_abs + tol_rel * range`` before each point, plus the engine's grazing band ``voxel / cos``
where a ray meets its surface obliquely, and the engine's sub-voxel test): a voxel is observed
occupied (majority cached class) where rays end in it at least as often as they pass, observed
free where they pass more often. A ray that skims a surface (the road under a distant point, a
wall's face) is no evidence against the voxels of that surface: without the grazing band, rays to
far road pass low through the nearer road voxels, whose endpoints are sparse at range, and call them
free (tests/labelgen/test_quality.py checks both against the toy scene's closed form).

Moving objects are where the other keyframes saw them, not where they are at ``t``, so the default
(``QualityConfig.dynamic='exclude'``) leaves the dynamic classes out: the held-out dynamic pixels only
carve, and the label voxels of dynamic classes are not scored (a static-map estimate, blind to the
dynamic-object handling). ``'all'`` (version 2) counts every held-out pixel whatever its class: it
cannot credit a moving object at its place at ``t`` and rewards labels that leave its other positions
in (a smear); ``'own_frame'`` judges dynamic classes by frame ``t``'s own dynamic pixels (which rewards
labels that keep those pixels' noise). ``bench_quality_estimate.py --sweep dynamic=all dynamic=own_frame``
ranks the suite under each.

The labels are scored against that observation over the observed voxels with the Occ3D
15-class protocol (:func:`~shelfocc.core.metrics.occ3d_scores`, one confusion matrix over the set):
the same voxel counting as the true mIoU15, with the held-out observation in place of the GT and
its camera mask. Components: ``voxel_iou`` (occupied vs free), ``voxel_precision``, ``voxel_recall``.

Rendered-view components (:func:`compare_view`): the labels rendered into each held-out camera
(:func:`~shelfocc.core.raycast.render.render_labels`, first-hit z-depth and class) and looked up at
each cached point (:func:`~shelfocc.core.raycast.render.labels_near_depth`): ``depth_agreement``
(cached surface points inside the grid that the labels hold within the tolerance), ``miss_rate``
(1 - that), ``semantic_agreement`` (same class among those), ``free_space_violation`` (rays whose
first rendered hit is before the cached depth minus the tolerance, i.e. through voxels the labels
call occupied), ``geo_agreement`` and ``ray_miou15`` (per-class ray IoU, RayIoU-like). With
``weighting='area'`` each pixel counts with its squared range (each surface voxel about once).

Parameters, fixed a priori (not fitted to the simulator's GT): ``tol_abs`` one voxel diagonal (the
entry of a voxel is up to that far from the surface in it), ``tol_rel`` 5 % (a typical monocular
AbsRel), offsets +-1, +-2 keyframes, every 4th pixel, the grazing band and sub-voxel test of the
engine's defaults (a voxel's slab, capped at a quarter of the range; 4 sub-cells per edge); the score
is the mIoU15 formula itself.
``benchmarks/bench_quality_estimate.py --sweep`` reports the ranking under other choices.
"""
from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Mapping, Sequence

import numpy as np

from shelfocc.core.classes import DYNAMIC_CLASSES, EVAL15_CLASSES, FREE, IGNORE, NUM_SEMANTIC, class_ids
from shelfocc.core.fusion import grazing_band
from shelfocc.core.geometry import cam2grid, scale_intrinsics, unproject_depth
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.metrics import occ3d_scores
from shelfocc.core.raycast.counting import count_ray_traversals
from shelfocc.core.raycast.render import labels_near_depth, pixel_grid, render_labels
from shelfocc.core.subvoxel import subvoxel_masks
from shelfocc.fileio import InputError, load_depth, load_labels, load_semantics
from shelfocc.fileio.infos import Frame, group_scenes, load_infos
from shelfocc.fileio.paths import DEPTH_EXT, SEMANTIC_EXT, check_file_entry, label_path, resolve_label_root

logger = logging.getLogger(__name__)

QUALITY_VERSION = '3'  # 2: the held-out observation's grazing band and sub-voxel test; 3: dynamic='exclude'


@dataclasses.dataclass(frozen=True)
class QualityConfig:
    """Parameters of the estimate (fixed a priori; see the module docstring)."""
    frame_offsets: tuple = (-2, -1, 1, 2)  #: keyframes t' = t + o whose views score frame t's labels
    stride: int = 4                        #: every stride-th pixel row and column
    tol_abs: float = 0.4 * 3 ** 0.5        #: m, depth tolerance at zero range (one voxel diagonal)
    tol_rel: float = 0.05                  #: depth tolerance growth with range
    min_depth: float = 0.5                 #: m, nearer cached depths are ignored
    #: 'area': a pixel counts with the squared range of what it sees (cached depth for the cached
    #: surface, rendered depth for the rendered voxel), so that each surface voxel counts about once
    #: whatever its range, as in the voxel metrics; 'pixel': every pixel counts once (RayIoU-like)
    weighting: str = 'area'
    samples: int = 5                       #: samples within the tolerance along a ray (surface look-up)
    #: sub-cells per voxel edge of the held-out observation's sub-voxel test (0 = off): a ray passing a
    #: voxel counts as evidence of free space only where it crosses a sub-cell the held-out points fill
    #: (the engine's ``conf_filter.subvoxel_div`` test, :mod:`shelfocc.core.subvoxel`)
    subvoxel_div: int = 4
    #: grazing band of the held-out observation: each ray also gets ``voxel / cos(angle to the surface
    #: normal)`` of band (it travels that far inside its surface's slab), capped at this fraction of its
    #: range (0 = off); the engine's ``conf_filter.grazing_max_rel`` rule (:func:`~shelfocc.core.fusion.grazing_band`)
    grazing_max_rel: float = 0.25
    #: Dynamic-class objects at keyframe ``t``: the other keyframes saw them elsewhere (a moving car) or not at
    #: all, so their free space and their hits say nothing of where the objects are at ``t``. ``'exclude'``
    #: (default): the held-out dynamic-class pixels give no occupancy (their rays still carve free space up to
    #: the band) and the voxels the labels give a dynamic class are left out of the score, which judges the
    #: static classes and the free space; ``'own_frame'``: the held-out dynamic pixels only carve, and frame
    #: ``t``'s own dynamic-class pixels observe the objects (voxels where they end at least as often as their
    #: rays pass; this rewards labels that keep those pixels' noise); ``'all'`` (version 2): every held-out
    #: pixel counts, whatever its class (labels that smear a moving object along its path match the other
    #: keyframes' positions of it, and a moving object where it is scores as its absence).
    dynamic: str = 'exclude'

    def __post_init__(self):
        if self.dynamic not in ('exclude', 'own_frame', 'all'):
            raise ValueError(f"QualityConfig.dynamic must be exclude|own_frame|all, got {self.dynamic!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class CachedView:
    """The sampled pixels of one camera's cached depth and semantics, and its pose."""
    name: str
    ego2global: np.ndarray
    cam2ego: np.ndarray
    cam2img: np.ndarray  #: at the cache resolution
    hw: tuple
    pixels: np.ndarray   #: (N,) int64 flat indices of valid samples
    depth: np.ndarray    #: (N,) float64 z-depth
    label: np.ndarray    #: (N,) uint8 class, 255 = none
    band: np.ndarray | None = None  #: (N,) float32 grazing band (m) of each sample, None if off


_DROP15 = np.array(class_ids(('others', 'other_flat')))
_DYN = np.zeros(256, dtype=bool)
_DYN[class_ids(DYNAMIC_CLASSES)] = True
_EVAL = np.zeros(256, dtype=bool)
_EVAL[class_ids(EVAL15_CLASSES)] = True


def load_views(frames: Sequence[Frame], depth_root: str, semantic_root: str,
               cfg: QualityConfig | None = None) -> list:
    """Per frame, the list of its cameras' :class:`CachedView` (sampled every ``cfg.stride`` pixels)."""
    cfg = cfg or QualityConfig()
    out = []
    for frame in frames:
        views = []
        for cam in frame.cameras:
            where = frame.where(cam.name)
            depth, _ = load_depth(cam.cache_path(depth_root, DEPTH_EXT), where)
            sem = load_semantics(cam.cache_path(semantic_root, SEMANTIC_EXT), where)
            if sem.shape != depth.shape:
                raise InputError(f'{where}: semantic map {sem.shape} and depth map {depth.shape} differ in size')
            h, w = depth.shape
            ih, iw = cam.image_hw()
            pix = pixel_grid((h, w), cfg.stride)
            d = depth.reshape(-1)[pix].astype(np.float64)
            with np.errstate(invalid='ignore'):
                ok = np.isfinite(d) & (d >= cfg.min_depth)
            k = scale_intrinsics(cam.cam2img, w / iw, h / ih)
            band = None
            if cfg.grazing_max_rel > 0:
                band = grazing_band(depth, k, VoxelGrid().voxel_size, cfg.grazing_max_rel).reshape(-1)[pix][ok]
            views.append(CachedView(cam.name, np.asarray(cam.ego2global, np.float64),
                                    np.asarray(cam.cam2ego, np.float64), k, (h, w), pix[ok], d[ok],
                                    sem.reshape(-1)[pix][ok], band))
        out.append(views)
    return out


def new_counts() -> dict:
    """Zeroed counters of :func:`compare_view`."""
    z = np.zeros(NUM_SEMANTIC, dtype=np.float64)
    return dict(tp=z.copy(), n_obs=z.copy(), n_pred=z.copy(), inside=0.0, outside=0.0, agree=0.0, agree_eval=0.0,
                sem_match=0.0, violation=0.0, violation_outside=0.0, miss=0.0, rays=0,
                hist=np.zeros((18, 18), np.int64))


def compare_view(rendered: dict, found: np.ndarray, depth: np.ndarray, label: np.ndarray, cfg: QualityConfig,
                 counts: dict) -> None:
    """Add one view's comparison of labels and cached depth/class to ``counts`` (in place).

    ``rendered``: :func:`~shelfocc.core.raycast.render.render_labels` of the view's pixels;
    ``found``: :func:`~shelfocc.core.raycast.render.labels_near_depth` at the cached depths.
    """
    r, lab = rendered['depth'], rendered['label'].astype(np.int64)
    exit_d = rendered['exit_depth']
    through = np.isfinite(exit_d)          # rays that cross the grid
    tau = cfg.tol_abs + cfg.tol_rel * depth
    inside = through & (depth < exit_d)
    outside = through & ~inside
    short = r < depth - tau                # labels occupy space the camera saw through
    viol_in = inside & short
    viol_out = outside & short
    got = found.astype(np.int64)
    agree = inside & (got >= 0)            # the cached surface point is occupied in the labels
    miss = inside & (got < 0)
    if cfg.weighting == 'area':
        w_obs = depth * depth
        w_pred = np.where(np.isfinite(r), r * r, 0.0)
    elif cfg.weighting == 'pixel':
        w_obs = np.ones(len(depth))
        w_pred = w_obs
    else:
        raise ValueError(f"weighting: expected 'area' or 'pixel', got {cfg.weighting!r}")
    counts['rays'] += int(len(depth))
    counts['inside'] += float(w_obs[inside].sum())
    counts['outside'] += float(outside.sum())
    counts['agree'] += float(w_obs[agree].sum())
    counts['violation'] += float(w_pred[viol_in].sum())
    counts['violation_outside'] += float(w_pred[viol_out].sum())
    counts['miss'] += float(w_obs[miss].sum())
    lab_obs = label.astype(np.int64)
    ev_obs = inside & (label != IGNORE) & _EVAL[lab_obs]
    tp = ev_obs & (got == lab_obs)
    wrong = ev_obs & (got >= 0) & ~tp & _EVAL[np.where(got >= 0, got, 255)]
    fp_ray = (viol_in & ev_obs | viol_out) & (lab >= 0) & _EVAL[np.where(lab >= 0, lab, 255)]
    counts['agree_eval'] += float(w_obs[agree & ev_obs].sum())
    counts['sem_match'] += float(w_obs[tp].sum())
    n = NUM_SEMANTIC
    counts['n_obs'] += np.bincount(lab_obs[ev_obs], weights=w_obs[ev_obs], minlength=n)[:n]
    counts['tp'] += np.bincount(lab_obs[tp], weights=w_obs[tp], minlength=n)[:n]
    counts['n_pred'] += (np.bincount(lab_obs[tp], weights=w_obs[tp], minlength=n)[:n]
                         + np.bincount(got[wrong], weights=w_obs[wrong], minlength=n)[:n]
                         + np.bincount(lab[fp_ray], weights=w_pred[fp_ray], minlength=n)[:n])


def _view_rays(views: Sequence, ego2global: np.ndarray) -> tuple:
    """The sampled pixels of ``views`` as rays in grid ``t`` (ego frame ``ego2global``): ``(origins (V, 3)
    float64, ids (N,) int32, ends (N, 3) float32, labels (N,) uint8, bands (N,) float32 or None)``."""
    origins, ids, ends, labels, bands = [], [], [], [], []
    for i, v in enumerate(views):
        c2g = cam2grid(ego2global, v.ego2global, v.cam2ego)
        h, w = v.hw
        dm = np.zeros(h * w, np.float32)
        dm[v.pixels] = v.depth
        pts, pix = unproject_depth(dm.reshape(h, w), v.cam2img, c2g, dtype=np.float32)
        lab = np.full(h * w, IGNORE, np.uint8)
        lab[v.pixels] = v.label
        origins.append(c2g[:3, 3])
        ids.append(np.full(len(pts), i, np.int32))
        ends.append(pts)
        labels.append(lab[pix])
        if v.band is not None:
            bm = np.zeros(h * w, np.float32)
            bm[v.pixels] = v.band
            bands.append(bm[pix])
    return (np.asarray(origins, np.float64).reshape(-1, 3), np.concatenate(ids), np.concatenate(ends),
            np.concatenate(labels), np.concatenate(bands) if views and len(bands) == len(views) else None)


def _observe(rays: tuple, grid: VoxelGrid, cfg: QualityConfig, hit: np.ndarray | None = None) -> tuple:
    """``(passes, occupied (X, Y, Z) bool, cls (X*Y*Z,) int16)`` of the rays ``(origins, ids, ends, labels,
    bands)`` (:func:`_view_rays`): occupied where rays with a hit (``hit``, default all) end at least as often
    as rays pass; ``cls`` the majority class of those ends in each occupied voxel (255 = none)."""
    origins, ids, ends, labels, bands = rays
    sub = subvoxel_masks(ends if hit is None else ends[hit], grid, cfg.subvoxel_div, dilate=0) \
        if cfg.subvoxel_div else None
    passes, hits = count_ray_traversals(origins, ids, ends, grid, end_is_hit=hit, band_abs=cfg.tol_abs,
                                        band_rel=cfg.tol_rel, sub_mask=sub, ray_band=bands,
                                        sub_div=cfg.subvoxel_div or 4)
    occ = (hits > 0) & (hits >= passes)
    cls = np.full(grid.num_voxels, IGNORE, np.int16)
    idx, ok = grid.points_to_indices(ends)
    known = ok & (labels != IGNORE) & (True if hit is None else hit)
    flat = grid.flat_index(idx[known])
    lab = labels[known].astype(np.int64)
    sel = occ.reshape(-1)[flat]
    if sel.any():
        key = flat[sel] * NUM_SEMANTIC + lab[sel]
        uk, cnt = np.unique(key, return_counts=True)
        vox, c = uk // NUM_SEMANTIC, uk % NUM_SEMANTIC
        order = np.lexsort((-cnt, vox))  # per voxel, the most frequent class first
        vox, c = vox[order], c[order]
        first = np.r_[True, vox[1:] != vox[:-1]]
        cls[vox[first]] = c[first]
    return passes, occ, cls


def heldout_voxels(views: Sequence, ego2global: np.ndarray, grid: VoxelGrid, cfg: QualityConfig,
                   own: Sequence | None = None) -> tuple:
    """Voxel states of grid ``t`` (ego frame ``ego2global``) seen by held-out views: ``(state, cls)``.

    The views' sampled pixels are cast as rays (camera to cached point, :func:`count_ray_traversals`,
    tolerance band ``tol_abs + tol_rel * range`` before the point): a voxel is observed occupied
    where rays end in it at least as often as they pass through it, observed free where they pass
    more often, unobserved otherwise. Unless ``cfg.dynamic == 'all'`` the held-out dynamic-class pixels
    only carve; with ``'own_frame'`` the dynamic-class pixels of ``own`` (frame ``t``'s views; none if None)
    observe their objects: their voxels are occupied where they end at least as often as their own rays pass.
    ``state``: ``(X, Y, Z) int8`` 1 occupied, 0 free, -1 unobserved; ``cls``: ``(X, Y, Z) int16`` majority
    cached class of the rays ending in an occupied voxel (255 = none).
    """
    rays = _view_rays(views, ego2global)
    passes, occ, cls = _observe(rays, grid, cfg, hit=None if cfg.dynamic == 'all' else ~_DYN[rays[3]])
    state = np.full(grid.shape, -1, np.int8)
    state[passes > 0] = 0
    state[occ] = 1
    if cfg.dynamic == 'own_frame' and own:
        o, i, e, lab, b = _view_rays(own, ego2global)
        d = _DYN[lab]
        if d.any():
            _, occ_t, cls_t = _observe((o, i[d], e[d], lab[d], None if b is None else b[d]), grid, cfg)
            state[occ_t] = 1
            cls[occ_t.reshape(-1)] = cls_t[occ_t.reshape(-1)]
    return state, cls.reshape(grid.shape)


def voxel_confusion(pred: np.ndarray, state: np.ndarray, cls: np.ndarray, drop_dynamic: bool = False) -> np.ndarray:
    """``(18, 18) int64`` confusion (rows: held-out observation, columns: labels) over observed voxels;
    occupied voxels of no class, ``others`` or ``other_flat`` are left out (as mIoU15 drops GT 0 and 12), and
    with ``drop_dynamic`` the voxels the labels give a dynamic class."""
    ref = np.where(state == 1, cls, FREE).astype(np.int64)
    keep = (state >= 0) & (ref != IGNORE) & ~np.isin(ref, _DROP15)
    if drop_dynamic:
        keep &= ~_DYN[pred]
    return np.bincount(18 * ref[keep] + pred[keep].astype(np.int64), minlength=18 * 18).reshape(18, 18)


def summarize_counts(counts: dict) -> dict:
    """The score and its components from accumulated counts (fractions in [0, 1], None if undefined)."""
    def frac(a, b):
        return float(a) / float(b) if b else None
    tp, n_obs, n_pred = counts['tp'], counts['n_obs'], counts['n_pred']
    per_class = {}
    for name, c in zip(EVAL15_CLASSES, class_ids(EVAL15_CLASSES)):
        den = n_obs[c] + n_pred[c] - tp[c]
        per_class[name] = float(tp[c] / den) if den else None
    vals = [v for v in per_class.values() if v is not None]
    miou = float(np.mean(vals)) if vals else None
    inside = counts['inside']
    viol = counts['violation'] + counts['violation_outside']
    hist = counts.get('hist')
    vox = occ3d_scores(hist) if hist is not None and hist.sum() else None
    occ = np.arange(18) != FREE
    tp_occ = hist[np.ix_(occ, occ)].sum() if vox else 0
    return dict(
        score=_none(vox['miou_15']) if vox else None,
        voxel_miou15=_none(vox['miou_15']) if vox else None,
        voxel_iou=_none(vox['geo_iou']) if vox else None,
        voxel_precision=frac(tp_occ, hist[:, occ].sum()) if vox else None,
        voxel_recall=frac(tp_occ, hist[occ, :].sum()) if vox else None,
        ray_miou15=miou,
        geo_agreement=frac(counts['agree'], inside + viol),
        depth_agreement=frac(counts['agree'], inside),
        semantic_agreement=frac(counts['sem_match'], counts['agree_eval']),
        free_space_violation=frac(viol, counts['agree'] + viol),
        miss_rate=frac(counts['miss'], inside),
        per_class_iou=per_class,
        rays=int(counts['rays']))


def _none(v: float) -> float | None:
    return None if v is None or v != v else float(v)


def add_counts(a: dict, b: dict) -> dict:
    """Sum of two counters (new dict)."""
    return {k: a[k] + b[k] for k in a}


def score_scene(frames: Sequence[Frame], label_files: dict, views: list, cfg: QualityConfig | None = None,
                grid: VoxelGrid | None = None) -> dict:
    """Counts of one scene: each frame's labels rendered into the views of the frames at the offsets.

    Args:
        frames: the scene's frames in time order.
        label_files: ``{token: labels.npz path}`` (frames without one are skipped and counted).
        views: :func:`load_views` of ``frames``.

    Returns:
        ``{'counts', 'frames_scored', 'frames_missing'}``.
    """
    cfg = cfg or QualityConfig()
    grid = grid or VoxelGrid()
    counts = new_counts()
    scored = missing = 0
    for t, frame in enumerate(frames):
        path = label_files.get(frame.token)
        if path is None or not os.path.isfile(path):
            missing += 1
            continue
        sem = load_labels(path, shape=grid.shape)['semantics']
        used = False
        held = [v for off in cfg.frame_offsets if off != 0 and 0 <= t + int(off) < len(frames)
                for v in views[t + int(off)] if len(v.pixels)]
        if held:
            state, cls = heldout_voxels(held, frame.ego2global, grid, cfg, own=[v for v in views[t] if len(v.pixels)])
            counts['hist'] += voxel_confusion(sem, state, cls, drop_dynamic=cfg.dynamic == 'exclude')
        for off in cfg.frame_offsets:
            t2 = t + int(off)
            if off == 0 or not 0 <= t2 < len(frames):
                continue
            for v in views[t2]:
                if not len(v.pixels):
                    continue
                c2g = cam2grid(frame.ego2global, v.ego2global, v.cam2ego)
                rendered = render_labels(sem, grid, c2g, v.cam2img, v.hw, v.pixels)
                found = labels_near_depth(sem, grid, c2g, v.cam2img, v.hw, v.pixels, v.depth,
                                          cfg.tol_abs + cfg.tol_rel * v.depth, samples=cfg.samples)
                compare_view(rendered, found, v.depth, v.label, cfg, counts)
                used = True
        scored += int(used)
    return dict(counts=counts, frames_scored=scored, frames_missing=missing)


def estimate_label_quality(data_root: str, info_file: str, depth_root: str, semantic_root: str,
                           labels_root: str, cfg: QualityConfig | None = None, scenes: Sequence[str] | None = None,
                           views_cache: dict | None = None, img_prefix: str = 'samples/{cam}') -> dict:
    """Estimate the quality of a label folder from the caches alone (no GT).

    Args:
        data_root, info_file, depth_root, semantic_root: the label run's inputs (README "Input contract").
        labels_root: the label folder (``<root>/gts/<scene>/<token>/labels.npz`` or ``<root>/<scene>/...``).
        cfg: :class:`QualityConfig` (default: the a-priori parameters).
        scenes: only these scenes (default: every scene of the info file with labels).
        views_cache: optional dict reused across calls on the same caches (scene -> views).
        img_prefix: the engine's ``inputs.img_prefix`` (image paths of infos without ``img_path`` folders).

    Returns:
        JSON-ready ``{'score', components..., 'scenes': {name: {...}}, 'config', 'version', 'seconds'}``.
    """
    _meta, infos = load_infos(info_file)
    grouped = group_scenes(infos, data_root, img_prefix, where=info_file, scenes=scenes)
    return score_label_set(grouped, depth_root, semantic_root, labels_root, cfg=cfg,
                           strict=scenes is not None, views_cache=views_cache)


def score_label_set(grouped: Mapping[str, Sequence[Frame]], depth_root: str, semantic_root: str, labels_root: str,
                    cfg: QualityConfig | None = None, strict: bool = False, views_cache: dict | None = None) -> dict:
    """:func:`estimate_label_quality` of scenes already parsed (``{scene: frames in time order}``, e.g. a
    run's plan), so the info file is not read again; ``strict``: a scene without labels is an error."""
    cfg = cfg or QualityConfig()
    t0 = time.perf_counter()
    base = resolve_label_root(labels_root)
    total = new_counts()
    per_scene = {}
    for name, frames in grouped.items():
        files = {f.token: label_path(base, name, f.token) for f in frames}
        for p in files.values():
            check_file_entry(p)           # a directory or a dangling link is named, not skipped
        files = {k: p for k, p in files.items() if os.path.isfile(p)}
        if not files:
            if strict:
                raise InputError(f'{labels_root}: no labels of scene {name}')
            continue
        key = (os.path.abspath(depth_root), os.path.abspath(semantic_root), name, cfg.stride, cfg.min_depth,
               cfg.grazing_max_rel)
        views = views_cache.get(key) if views_cache is not None else None
        if views is None:
            views = load_views(frames, depth_root, semantic_root, cfg)
            if views_cache is not None:
                views_cache[key] = views
        ts = time.perf_counter()
        res = score_scene(frames, files, views, cfg)
        total = add_counts(total, res['counts'])
        s = summarize_counts(res['counts'])
        s.update(frames_scored=res['frames_scored'], frames_missing=res['frames_missing'],
                 seconds=round(time.perf_counter() - ts, 2))
        per_scene[name] = s
    if not per_scene:
        raise InputError(f'{labels_root}: no label file of any scene of {sorted(grouped)}')
    out = summarize_counts(total)
    out.update(scenes=per_scene, config=cfg.to_dict(), version=QUALITY_VERSION,
               seconds=round(time.perf_counter() - t0, 2))
    return out


def meta_record(grouped: Mapping[str, Sequence[Frame]], depth_root: str, semantic_root: str, label_dir: str,
                cfg: QualityConfig | None = None) -> dict:
    """The estimate of parsed scenes in the form ``meta.json`` records it (``write_outputs(..., quality=...)``):
    the set's score and per scene the score and its components (no per-class detail)."""
    res = score_label_set(grouped, depth_root, semantic_root, label_dir, cfg=cfg, strict=True)
    keys = ('score', 'voxel_miou15', 'voxel_iou', 'voxel_precision', 'voxel_recall', 'ray_miou15',
            'depth_agreement', 'semantic_agreement', 'free_space_violation', 'miss_rate', 'frames_scored')
    return dict(version=res['version'], config=res['config'], score=res['score'],
                scenes={n: {k: s.get(k) for k in keys} for n, s in res['scenes'].items()})
