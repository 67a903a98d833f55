"""A simulated foundation model: corrupt perfect depth and semantic maps the way real models err.

Depth (in this order): per-image scale bias, spatially correlated multiplicative noise, an
optional second such error whose std grows with range (``range_noise``), a large bogus depth on
the sky, flying pixels at depth discontinuities (object borders against the sky included when the
sky has its bogus depth), outliers. Semantics: missed small objects, optional region-level
confusion (whole segments, e.g. a car named truck), label bleeding of objects onto the
background, confusion of similar classes in blobs, spurious manmade/vegetation blobs in the sky
next to structures, which :func:`simulate_fm` also gives the depth of that structure. The optional
corruptions are off by default and draw no random numbers then. Parameters:
:class:`~.config.FMConfig`.
"""
from __future__ import annotations

import cv2
import numpy as np

from shelfocc.core.classes import CLASS_TO_ID, IGNORE
from shelfocc.synthetic.config import FMConfig

OBJECT_MAX = 10  # classes 0..10 are objects (things)
CONFUSION_PAIRS = ((CLASS_TO_ID['sidewalk'], CLASS_TO_ID['driveable_surface']),
                   (CLASS_TO_ID['terrain'], CLASS_TO_ID['vegetation']))
SKY_CLASSES = (CLASS_TO_ID['manmade'], CLASS_TO_ID['vegetation'])


def smooth_field(rng: np.random.Generator, hw: tuple[int, int], sigma: float) -> np.ndarray:
    """``(H, W) float32`` zero-mean, unit-std Gaussian random field of correlation length ``sigma`` px.

    Drawn on a grid coarser by ``sigma // 3`` and bilinearly upsampled (same statistics, less work).
    """
    h, w = int(hw[0]), int(hw[1])
    f = int(max(1, sigma // 3))
    small = (-(-h // f), -(-w // f))
    field = rng.standard_normal(small, dtype=np.float32)
    if sigma > 0:
        field = cv2.GaussianBlur(field, (0, 0), sigmaX=float(sigma) / f, borderType=cv2.BORDER_REFLECT)
    if f > 1:
        field = cv2.resize(field, (small[1] * f, small[0] * f), interpolation=cv2.INTER_LINEAR)[:h, :w]
    std = float(field.std())
    return (field - field.mean()) / (std if std > 0 else 1.0)


def _blobs(rng, hw, frac: float, sigma: float, where: np.ndarray) -> np.ndarray:
    """Bool mask of smooth blobs covering about ``frac`` of the pixels in ``where``."""
    if frac <= 0 or not where.any():
        return np.zeros(hw, dtype=bool)
    f = smooth_field(rng, hw, sigma)
    thr = np.quantile(f[where], 1.0 - min(frac, 1.0))
    return where & (f >= thr)


def corrupt_depth(depth: np.ndarray, cfg: FMConfig, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Simulated depth prediction.

    Args:
        depth: ``(H, W) float32`` perfect z-depth (0 = sky / invalid).

    Returns:
        ``depth_sim (H, W) float32``, ``conf (H, W) float32`` in (0, 1], and a dict of the
        per-image draws (``scale``, ``sky_depth``, ``outlier_mask``, ``flying_mask``) for tests.
    """
    depth = np.asarray(depth, dtype=np.float32)
    hw = depth.shape
    valid = depth > 0
    scale = float(rng.normal(1.0, cfg.scale_sigma)) if cfg.scale_sigma > 0 else 1.0
    out = depth * scale
    conf = np.ones(hw, dtype=np.float32)
    if cfg.rel_noise > 0:
        field = smooth_field(rng, hw, cfg.noise_corr_px)
        out = out * np.clip(1.0 + cfg.rel_noise * field, 0.5, 1.5)
        conf -= np.clip(0.2 * np.abs(field), 0, 0.3).astype(np.float32)
    if cfg.range_noise > 0:  # drawn only when on: the default's random stream is unchanged
        field = smooth_field(rng, hw, cfg.range_noise_corr_px)
        out = out * np.clip(1.0 + cfg.range_noise * depth * field, 0.5, 1.5)
    sky = ~valid
    sky_depth = 0.0
    sky_fill = np.zeros(hw, dtype=np.float32)
    if cfg.sky_depth_range is not None and sky.any():
        lo, hi = cfg.sky_depth_range
        sky_depth = float(rng.uniform(lo, hi))
        f = smooth_field(rng, hw, 20.0)
        sky_fill[sky] = sky_depth * np.clip(1.0 + 0.1 * f[sky], 0.5, 1.5)
    flying = np.zeros(hw, dtype=bool)
    if cfg.flying_px > 0:
        # blend across discontinuities of the predicted scene: with a bogus sky depth, object
        # borders against the sky fly towards it too (streaks behind crowns and roofs)
        ref = np.where(valid, depth * scale, sky_fill).astype(np.float32)
        k = np.ones((2 * cfg.flying_px + 1,) * 2, np.uint8)
        far = cv2.dilate(ref, k)
        near = cv2.erode(np.where(ref > 0, ref, 1e9).astype(np.float32), k)
        flying = valid & (near < 1e8) & (far > cfg.edge_ratio * near)
        a = rng.uniform(0, 1, size=int(flying.sum())).astype(np.float32)
        out[flying] = a * near[flying] + (1 - a) * far[flying]
        conf[flying] *= 0.4
    if sky_depth > 0:
        out[sky] = sky_fill[sky]
        conf[sky] = 0.1
    outliers = np.zeros(hw, dtype=bool)
    if cfg.outlier_frac > 0 and valid.any():
        idx = np.flatnonzero(valid)
        n = int(round(cfg.outlier_frac * idx.size))
        pick = rng.choice(idx, size=n, replace=False)
        outliers.flat[pick] = True
        out.flat[pick] = rng.uniform(cfg.outlier_range[0], cfg.outlier_range[1], size=n)
        conf.flat[pick] = rng.uniform(0.2, 1.0, size=n)
    conf = np.clip(conf, 0.05, 1.0)
    draws = dict(scale=scale, sky_depth=sky_depth, outlier_mask=outliers, flying_mask=flying)
    return out.astype(np.float32), conf.astype(np.float32), draws


def _drop_small_objects(sem, cfg, rng):
    out = sem.copy()
    for c in range(OBJECT_MAX + 1):
        mask = (sem == c).astype(np.uint8)
        if not mask.any():
            continue
        n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] >= cfg.small_object_px or rng.random() >= cfg.small_object_drop:
                continue
            x, y, w, h = (int(stats[i, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                     cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
            y0, y1 = max(y - 2, 0), min(y + h + 2, sem.shape[0])
            x0, x1 = max(x - 2, 0), min(x + w + 2, sem.shape[1])
            ring = sem[y0:y1, x0:x1]
            bg = ring[(ring > OBJECT_MAX) & (ring != IGNORE)]
            fill = np.bincount(bg).argmax() if bg.size else IGNORE
            box = out[y:y + h, x:x + w]
            box[lab[y:y + h, x:x + w] == i] = fill
    return out


def _confuse_regions(sem, cfg, rng):
    """Each connected segment (8-connected) of a class of ``cfg.region_confusion_pairs`` takes its
    partner's label with probability ``cfg.region_confusion`` (one draw per segment, in class order)."""
    out = sem.copy()
    partner = {}
    for a, b in cfg.region_confusion_pairs:
        ia, ib = CLASS_TO_ID[a], CLASS_TO_ID[b]
        partner[ia], partner[ib] = ib, ia
    for c in sorted(partner):
        mask = (sem == c).astype(np.uint8)
        if not mask.any():
            continue
        n, lab = cv2.connectedComponents(mask, connectivity=8)
        flip = np.flatnonzero(rng.random(n - 1) < cfg.region_confusion) + 1
        if flip.size:
            out[np.isin(lab, flip)] = partner[c]
    return out


def corrupt_semantics(sem: np.ndarray, cfg: FMConfig, rng: np.random.Generator) -> np.ndarray:
    """Simulated segmentation: ``(H, W) uint8`` Occ3D ids (255 = sky) from the perfect map."""
    sem = np.asarray(sem, dtype=np.uint8)
    hw = sem.shape
    out = sem.copy()
    if cfg.small_object_px > 0 and cfg.small_object_drop > 0:
        out = _drop_small_objects(out, cfg, rng)
    if cfg.region_confusion > 0:
        out = _confuse_regions(out, cfg, rng)
    if cfg.bleed_px > 0:
        obj = np.where(out <= OBJECT_MAX, out.astype(np.int32) + 1, 0).astype(np.uint8)
        dil = cv2.dilate(obj, np.ones((2 * cfg.bleed_px + 1,) * 2, np.uint8))
        bleed = (obj == 0) & (dil > 0)
        out[bleed] = dil[bleed] - 1
    if cfg.confusion_frac > 0:
        for a, b in CONFUSION_PAIRS:
            where = (out == a) | (out == b)
            blob = _blobs(rng, hw, cfg.confusion_frac, 8.0, where)
            sa, sb = blob & (out == a), blob & (out == b)
            out[sa], out[sb] = b, a
    if cfg.sky_label_frac > 0:
        sky = out == IGNORE
        near = cv2.dilate((~sky).astype(np.uint8), np.ones((2 * cfg.sky_label_reach + 1,) * 2, np.uint8)) > 0
        blob = _blobs(rng, hw, cfg.sky_label_frac, 4.0, sky & near)
        pick = smooth_field(rng, hw, 10.0) > 0
        out[blob & pick] = SKY_CLASSES[0]
        out[blob & ~pick] = SKY_CLASSES[1]
    return out


def corrupt_instances(inst: np.ndarray, sem_sim: np.ndarray, cfg: FMConfig, rng: np.random.Generator
                      ) -> np.ndarray:
    """Simulated instance map: ``(H, W) uint16`` ids (0 = none) from the perfect one and the simulated
    semantics. Pixels the segmenter left without a class get no id; object pixels it gained by bleeding take
    the id of the object they bled from (the same dilation); then, per object in id order, a missed id
    (``inst_miss``), a split in two (``inst_split``) and a merge with a touching object (``inst_merge``).
    Ids are renumbered 1..K. Uses its own random stream: the depth and class maps do not change."""
    ids = np.asarray(inst, np.uint16).copy()
    ids[sem_sim == IGNORE] = 0
    if cfg.bleed_px > 0:
        dil = cv2.dilate(ids, np.ones((2 * cfg.bleed_px + 1,) * 2, np.uint8))
        gained = (ids == 0) & (sem_sim <= OBJECT_MAX) & (dil > 0)
        ids[gained] = dil[gained]
    out = ids.astype(np.int64)
    objs = np.unique(out[out > 0])
    nxt = int(objs.max(initial=0)) + 1
    min_split = max(2 * int(cfg.small_object_px), 50)
    for o in objs:
        u = rng.random(3)
        m = out == o
        if not m.any():  # merged into another already
            continue
        if u[0] < cfg.inst_miss:
            out[m] = 0
            continue
        if u[1] < cfg.inst_split and m.sum() >= min_split:
            r, c = np.nonzero(m)
            a = rng.uniform(0, np.pi)
            side = (r - r.mean()) * np.cos(a) + (c - c.mean()) * np.sin(a) > 0
            out[r[side], c[side]] = nxt
            nxt += 1
        if u[2] < cfg.inst_merge:
            ring = (cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0) & ~m
            other = np.unique(out[ring & (out > 0) & (out != o)])
            if len(other):
                out[out == other[0]] = o
    vals, inv = np.unique(out, return_inverse=True)
    return (inv.reshape(out.shape) + (1 if vals[0] > 0 else 0)).astype(np.uint16)


def _sky_label_depth(depth_gt, sem_sim, depth_sim, reach):
    """Sky pixels (perfect depth 0) that the simulated segmentation labels take the depth of the
    farthest structure within ``reach`` px (the model extends that structure into the sky)."""
    sky = depth_gt <= 0
    labelled = sky & (sem_sim != IGNORE)
    if not labelled.any():
        return depth_sim
    far = cv2.dilate(np.where(sky, 0, depth_sim).astype(np.float32),
                     np.ones((2 * reach + 1,) * 2, np.uint8))
    out = depth_sim.copy()
    ok = labelled & (far > 0)
    out[ok] = far[ok]
    return out


def simulate_fm(depth: np.ndarray, sem: np.ndarray, cfg: FMConfig, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(depth_sim, conf, sem_sim)`` from perfect ``(H, W)`` depth and semantics (see module doc)."""
    d, conf, _ = corrupt_depth(depth, cfg, rng)
    s = corrupt_semantics(sem, cfg, rng)
    if cfg.sky_label_frac > 0:
        d = _sky_label_depth(np.asarray(depth), s, d, cfg.sky_label_reach)
    return d, conf, s
