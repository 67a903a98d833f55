"""Named noise profiles of the simulated foundation model and named scene layouts: the robustness
suite that the label engine is measured against (``benchmarks/bench_label_quality.py``).

A **profile** is a dict of :class:`~.config.FMConfig` overrides on top of the FMConfig defaults
(``default`` is ``{}``: today's simulated model, exactly). Every strong profile changes one kind of
error of ``default`` and keeps the others, so a drop from ``default`` to it names its cause:

=================  =========================================================================
``clean``          every corruption off (the perfect depth and semantics)
``mild``           every corruption of ``default``, about a third of its strength
``default``        today's simulated model (the demo's caches)
``scale_bias``     per-image scale bias of sd 4.5 % (``default``: 3 %)
``range_noise``    plus a correlated relative depth error whose sd grows with range, 0.2 %/m
                   (4 % at 20 m, 8 % at 40 m), on a 24 px correlation length
``flying_outliers`` flying-pixel band of 4 px at jumps over 15 %, 3 % outliers
``weak_segmenter`` small objects below 400 px missed with p 0.9, 4 px label bleeding, 15 % blob
                   confusion, 25 % of segments relabelled car<->truck and sidewalk<->terrain,
                   12 % hallucinated structure in the sky
``harsh``          all of the above stressors at once, a little weaker each
=================  =========================================================================

The profiles are defined for maps of ``PROFILE_MAP_HW`` (225 x 400). At another map size
:func:`fm_profile` scales their pixel-defined corruptions to the same angular size (the correlation
lengths, the flying-pixel and bleeding bands and the sky reach by the linear factor, the small-object
area by its square): a foundation model's errors live in the image, not in the cache's pixel grid, so a
profile means the same model at every resolution.

A **layout** is a dict of :class:`~.config.SyntheticConfig` overrides (seed, road, spacing of
buildings and trees, traffic); the sequence length and map size are set by the caller.
"""
from __future__ import annotations

import dataclasses
import numbers

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.synthetic.config import FMConfig, SyntheticConfig, fm_from_dict

#: the map size ``(H, W)`` the profiles' pixel-defined corruptions are given for (:func:`at_map_size`)
PROFILE_MAP_HW = (225, 400)

#: every corruption of the simulated model off
FM_OFF = dict(scale_sigma=0.0, rel_noise=0.0, flying_px=0, outlier_frac=0.0, sky_depth_range=None,
              sky_label_frac=0.0, bleed_px=0, confusion_frac=0.0, small_object_px=0, small_object_drop=0.0,
              range_noise=0.0, region_confusion=0.0)

#: name -> FMConfig overrides (on top of the FMConfig defaults)
FM_PROFILES = {
    'clean': dict(FM_OFF),
    'mild': dict(scale_sigma=0.01, rel_noise=0.01, flying_px=1, outlier_frac=0.0015, sky_label_frac=0.015,
                 bleed_px=1, confusion_frac=0.03, small_object_drop=0.25),
    'default': {},
    'scale_bias': dict(scale_sigma=0.045),
    'range_noise': dict(range_noise=0.002, range_noise_corr_px=24.0),
    'flying_outliers': dict(flying_px=4, edge_ratio=1.15, outlier_frac=0.03),
    'weak_segmenter': dict(small_object_px=400, small_object_drop=0.9, bleed_px=4, confusion_frac=0.15,
                           region_confusion=0.25, region_confusion_pairs=(('car', 'truck'), ('sidewalk', 'terrain')),
                           sky_label_frac=0.12),
    'harsh': dict(scale_sigma=0.04, rel_noise=0.04, range_noise=0.0015, flying_px=3, edge_ratio=1.2,
                  outlier_frac=0.015, bleed_px=3, confusion_frac=0.12, region_confusion=0.15,
                  small_object_px=300, small_object_drop=0.85, sky_label_frac=0.08),
}

#: name -> one line on what the profile stresses
PROFILE_DESCRIPTIONS = {
    'clean': 'perfect depth and semantics',
    'mild': 'every default corruption at about a third',
    'default': "today's simulated foundation model",
    'scale_bias': 'per-image depth scale bias, sd 4.5 %',
    'range_noise': 'correlated relative depth error growing with range, sd 0.2 %/m',
    'flying_outliers': 'flying pixels (4 px band, 15 % jumps) and 3 % outliers',
    'weak_segmenter': 'missed small objects, 4 px bleeding, region confusion car/truck sidewalk/terrain',
    'harsh': 'all stressors at once',
}

#: name -> SyntheticConfig overrides (the sequence length and map size are the caller's)
LAYOUTS = {
    # seed 0, the generator defaults: a straight, then a 90 degree left turn, works zone, bus
    'default': {},
    # another seed on a tighter right turn that starts at once, denser buildings, trees and
    # parked cars, more traffic and pedestrians
    'dense_right_turn': dict(seed=1, straight_len=40.0, turn_radius=35.0, turn_deg=-75.0, building_spacing=10.0,
                             tree_spacing=6.0, parked_car_spacing=9.0, num_moving_cars=12, num_pedestrians=16),
}

LAYOUT_DESCRIPTIONS = {
    'default': 'seed 0, straight then 90 deg left turn (the demo layout)',
    'dense_right_turn': 'seed 1, 75 deg right turn from the start, denser buildings/trees/parking, more traffic',
}

_FRACTIONS = ('outlier_frac', 'sky_label_frac', 'confusion_frac', 'small_object_drop', 'region_confusion')
_NON_NEGATIVE = ('scale_sigma', 'rel_noise', 'noise_corr_px', 'range_noise', 'range_noise_corr_px')
_COUNTS = ('flying_px', 'sky_label_reach', 'bleed_px', 'small_object_px')


def validate_fm(cfg: FMConfig, where: str = 'fm') -> FMConfig:
    """Check every field of ``cfg`` for type and range; raises ``ValueError`` naming the field."""
    def bad(name, why):
        raise ValueError(f'{where}: {name}={getattr(cfg, name)!r} {why}')

    for name in _FRACTIONS + _NON_NEGATIVE + ('edge_ratio',):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or v != v:
            bad(name, 'must be a number')
    for name in _COUNTS:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 0:
            bad(name, 'must be an integer >= 0')
    for name in _FRACTIONS:
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            bad(name, 'must lie in [0, 1]')
    for name in _NON_NEGATIVE:
        if getattr(cfg, name) < 0:
            bad(name, 'must be >= 0')
    if cfg.scale_sigma > 0.3 or cfg.rel_noise > 0.3:
        bad('scale_sigma' if cfg.scale_sigma > 0.3 else 'rel_noise', 'above 0.3 is no depth model')
    if cfg.range_noise > 0.02:
        bad('range_noise', 'above 0.02 per metre is no depth model (it is clipped to +-50 % anyway)')
    if not cfg.edge_ratio > 1.0:
        bad('edge_ratio', 'must be > 1')
    lo, hi = _pair(cfg, 'outlier_range', where)
    if not 0 < lo < hi:
        bad('outlier_range', 'must be (lo, hi) with 0 < lo < hi')
    if cfg.sky_depth_range is not None:
        lo, hi = _pair(cfg, 'sky_depth_range', where)
        if not 0 < lo <= hi:
            bad('sky_depth_range', 'must be None or (lo, hi) with 0 < lo <= hi')
    try:
        pairs = [tuple(p) for p in cfg.region_confusion_pairs]
    except TypeError:
        pairs = None
    if pairs is None or any(len(p) != 2 for p in pairs):
        bad('region_confusion_pairs', 'must be a sequence of (class, class) name pairs')
    for a, b in pairs:
        for c in (a, b):
            if c not in CLASS_TO_ID or c == 'free':
                bad('region_confusion_pairs', f'names an unknown class {c!r}')
        if a == b:
            bad('region_confusion_pairs', f'pairs {a!r} with itself')
    seen = [c for p in pairs for c in p]
    if len(seen) != len(set(seen)):
        bad('region_confusion_pairs', 'names a class in two pairs')
    return cfg


def _pair(cfg: FMConfig, name: str, where: str) -> tuple:
    v = getattr(cfg, name)
    try:
        lo, hi = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f'{where}: {name}={v!r} must be a pair of numbers') from None
    return lo, hi


def at_map_size(fm: FMConfig, map_hw: tuple) -> FMConfig:
    """``fm`` (defined for maps of ``PROFILE_MAP_HW``) for maps of ``map_hw``: its pixel lengths times
    ``s = sqrt(H W / (225 * 400))`` (integer ones rounded, at least 1 where they were), its pixel area
    ``small_object_px`` times ``s ** 2``; the same object at ``PROFILE_MAP_HW``."""
    h, w = (int(x) for x in map_hw)
    if not (h > 0 and w > 0):
        raise ValueError(f'map_hw must be two positive sizes, got {map_hw!r}')
    s = ((h * w) / (PROFILE_MAP_HW[0] * PROFILE_MAP_HW[1])) ** 0.5
    if s == 1.0:
        return fm

    def length(v: int) -> int:
        return max(1, int(round(v * s))) if v > 0 else 0
    return dataclasses.replace(fm, noise_corr_px=fm.noise_corr_px * s, range_noise_corr_px=fm.range_noise_corr_px * s,
                               flying_px=length(fm.flying_px), bleed_px=length(fm.bleed_px),
                               sky_label_reach=length(fm.sky_label_reach),
                               small_object_px=int(round(fm.small_object_px * s * s)))


def fm_profile(name: str, map_hw: tuple | None = None) -> FMConfig:
    """The validated :class:`FMConfig` of a named profile for maps of ``map_hw`` (default
    ``PROFILE_MAP_HW``; see :func:`at_map_size`); an unknown name is a ``KeyError``."""
    if name not in FM_PROFILES:
        raise KeyError(f'unknown FM profile {name!r}; known: {list(FM_PROFILES)}')
    base = dataclasses.asdict(FMConfig())
    base.update(FM_PROFILES[name])
    fm = validate_fm(fm_from_dict(base, where=f'FM profile {name!r}'), where=f'FM profile {name!r}')
    return at_map_size(fm, map_hw) if map_hw is not None else fm


def layout_config(name: str, **overrides: object) -> SyntheticConfig:
    """The :class:`SyntheticConfig` of a named layout with ``overrides`` (None values skipped)."""
    if name not in LAYOUTS:
        raise KeyError(f'unknown layout {name!r}; known: {list(LAYOUTS)}')
    d = dict(LAYOUTS[name])
    d.update({k: v for k, v in overrides.items() if v is not None})
    return SyntheticConfig(**d)


def validate_all() -> None:
    """Validate every profile and layout (raises on the first bad one)."""
    for name in FM_PROFILES:
        fm_profile(name)
    for name in LAYOUTS:
        layout_config(name)
    missing = (set(FM_PROFILES) ^ set(PROFILE_DESCRIPTIONS)) | (set(LAYOUTS) ^ set(LAYOUT_DESCRIPTIONS))
    if missing:
        raise ValueError(f'profiles or layouts without a description (or the reverse): {sorted(missing)}')
