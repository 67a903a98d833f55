"""Typed configuration of the synthetic nuScenes-like generator and of the simulated foundation model.

Configs on disk are plain-python ``key = value`` files (mmengine style, see
``configs/synthetic/default.py``); :func:`load_config` reads one into a :class:`SyntheticConfig`.
Unknown keys are errors that name the key and the file.
"""
from __future__ import annotations

import dataclasses
import runpy
from dataclasses import dataclass, field
from typing import Any

#: Ground cross-section of the road, by signed lateral offset ``d`` from the centreline (left > 0):
#: ``(side, d_min, d_max, class name, top height in m)``; side is 'both', 'left' or 'right'.
#: Anything beyond the last band is terrain at height 0.
DEFAULT_PROFILE = (
    ('both', 0.0, 6.0, 'driveable_surface', 0.0),
    ('right', 6.0, 9.0, 'sidewalk', 0.15),
    ('right', 9.0, 12.0, 'terrain', 0.0),
    ('left', 6.0, 7.5, 'terrain', 0.0),
    ('left', 7.5, 10.5, 'sidewalk', 0.15),
    ('left', 10.5, 14.0, 'terrain', 0.0),
    ('left', 14.0, 16.0, 'other_flat', 0.0),
)


@dataclass
class FMConfig:
    """Simulated foundation model: how the depth and semantic caches under ``*/sim`` are corrupted.

    Every corruption is off when its strength is 0. Deterministic per (seed, scene, frame, camera).
    """

    scale_sigma: float = 0.03
    """Std of the per-image multiplicative depth scale bias ``s ~ N(1, scale_sigma)``."""
    rel_noise: float = 0.03
    """Std of the multiplicative, spatially correlated relative depth noise."""
    noise_corr_px: float = 6.0
    """Correlation length (Gaussian blur sigma, map pixels) of the relative depth noise."""
    flying_px: int = 2
    """Half-width (map pixels) of the band around depth discontinuities whose depths are blended
    between the fore- and background depth (flying pixels; against the sky too when
    ``sky_depth_range`` is set); 0 disables."""
    edge_ratio: float = 1.25
    """A pixel is at a depth discontinuity when max/min depth in its window exceeds this ratio."""
    outlier_frac: float = 0.005
    """Share of valid pixels replaced by a uniformly random depth in ``outlier_range``."""
    outlier_range: tuple = (1.0, 80.0)
    """Depth range (m) of outliers."""
    sky_depth_range: tuple = (200.0, 1000.0)
    """Sky pixels (no hit) get a bogus smooth depth drawn in this range (m); None keeps 0."""
    sky_label_frac: float = 0.05
    """Share of the sky pixels within ``sky_label_reach`` of a structure that get a manmade or
    vegetation label (blobs) instead of 255; their depth becomes the nearby structure's depth
    (a hallucinated extension of buildings and crowns: floaters in labels built from them)."""
    sky_label_reach: int = 12
    """Only sky pixels within this many pixels of a non-sky pixel can get a label."""
    bleed_px: int = 2
    """Object labels (classes 0..10) are dilated by this many pixels onto the background."""
    confusion_frac: float = 0.08
    """Share (blobs) of pixels of a confusable class relabelled to its partner
    (sidewalk<->driveable_surface, terrain<->vegetation)."""
    small_object_px: int = 150
    """Object segments (classes 0..10) smaller than this many pixels may be missed (at 225x400:
    pedestrians beyond ~25 m, traffic cones beyond ~12 m)."""
    small_object_drop: float = 0.7
    """Probability that a small object segment is missed (relabelled as the surrounding class)."""
    range_noise: float = 0.0
    """Growth of the relative depth error with range: a second multiplicative, spatially correlated
    error of std ``range_noise * d`` at true depth ``d`` (per metre; 0.002 gives 8 % at 40 m).
    Off (0) by default."""
    range_noise_corr_px: float = 24.0
    """Correlation length (map pixels) of the range-growing depth error."""
    region_confusion: float = 0.0
    """Probability that a whole connected segment of a class of ``region_confusion_pairs`` takes
    its partner's label (a segmenter naming a region wrongly, e.g. a car as a truck). Off (0) by
    default."""
    region_confusion_pairs: tuple = (('car', 'truck'), ('sidewalk', 'terrain'))
    """Class-name pairs confused at region level (both directions)."""
    inst_merge: float = 0.0
    """Instance maps: probability that an object's mask merges with a touching object's (one id for both)."""
    inst_split: float = 0.0
    """Instance maps: probability that an object's mask is split in two along a random line through its
    centre (objects of at least ``2 * small_object_px`` pixels, or 50)."""
    inst_miss: float = 0.0
    """Instance maps: probability that an object keeps its class but gets no instance id (0)."""


#: SyntheticConfig fields a scene of ``scene_layouts`` may override: what draws its layout and ego path.
LAYOUT_FIELDS = ('seed', 'ego_speed', 'ego_start_s', 'ego_lane_d', 'straight_len', 'turn_radius', 'turn_deg',
                 'ground_profile', 'building_spacing', 'tree_spacing', 'pole_spacing', 'parked_car_spacing',
                 'num_moving_cars', 'num_pedestrians', 'with_bus', 'with_bicycle', 'with_works')

#: FMConfig fields left out of :meth:`SyntheticConfig.to_dict` while their switch (the key) is
#: off, so that roots and meta files written before these corruptions existed keep their config.
FM_OPTIONAL_FIELDS = {'range_noise': ('range_noise', 'range_noise_corr_px'),
                      'region_confusion': ('region_confusion', 'region_confusion_pairs'),
                      'inst_merge': ('inst_merge',), 'inst_split': ('inst_split',), 'inst_miss': ('inst_miss',)}


#: FMConfig fields added after the robustness suite's caches were keyed by the whole FMConfig: left out of
#: :func:`fm_asdict` at these (off) values, so those caches keep their keys.
FM_HASH_NEUTRAL = {'inst_merge': 0.0, 'inst_split': 0.0, 'inst_miss': 0.0}


def fm_asdict(fm: FMConfig) -> dict:
    """``dataclasses.asdict(fm)`` without the :data:`FM_HASH_NEUTRAL` fields at their off values (for keys)."""
    d = dataclasses.asdict(fm)
    for k, off in FM_HASH_NEUTRAL.items():
        if d.get(k) == off:
            del d[k]
    return d


@dataclass
class SyntheticConfig:
    """Parameters of the procedural nuScenes-like driving sequence (see :mod:`shelfocc.synthetic`)."""

    seed: int = 0
    """Master seed: layout, agents and the simulated foundation model derive from it."""
    num_scenes: int = 1
    """Number of scenes (each its own layout), named ``synth-0000`` ...; splits are per frame."""
    num_frames: int = 40
    """Keyframes per scene (2 Hz)."""
    frame_interval_us: int = 500_000
    """Keyframe spacing in microseconds (2 Hz)."""
    cameras: tuple = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT',
                      'CAM_BACK_RIGHT')
    """Cameras to render, a subset of the nuScenes rig."""
    image_hw: tuple = (450, 800)
    """Size of the written RGB images; intrinsics in the info file are at this size."""
    map_hw: tuple = (225, 400)
    """Size of the depth and semantic caches (the scene is rendered at this size; images are
    upsampled from it with bilinear interpolation)."""
    ego_speed: float = 7.0
    """Ego speed in m/s."""
    ego_start_s: float = 40.0
    """Arc length of the road centreline where the ego starts."""
    ego_lane_d: float = -1.75
    """Lateral offset (m, left > 0) of the ego lane centre."""
    straight_len: float = 80.0
    """Length of the straight road before the turn (m)."""
    turn_radius: float = 50.0
    """Radius of the turn (m)."""
    turn_deg: float = 90.0
    """Turn angle in degrees (> 0 left)."""
    ground_profile: tuple = DEFAULT_PROFILE
    """Road cross-section bands, see ``DEFAULT_PROFILE``."""
    building_spacing: float = 14.0
    """Mean spacing (m of road) of buildings on each side."""
    tree_spacing: float = 9.0
    """Mean spacing of trees along each terrain strip."""
    pole_spacing: float = 25.0
    """Spacing of street poles along the sidewalks."""
    parked_car_spacing: float = 12.0
    """Mean spacing of parked cars along each parking strip."""
    num_moving_cars: int = 8
    """Moving cars (ahead of/behind the ego and oncoming)."""
    num_pedestrians: int = 10
    """Walking pedestrians on the sidewalks."""
    with_bus: bool = True
    """Add an oncoming bus and a parked truck with a trailer."""
    with_bicycle: bool = True
    """Add a cyclist on the right road edge and an oncoming motorcycle."""
    with_works: bool = True
    """Add a road-works zone (barriers, traffic cones, a construction vehicle) on the left road edge."""
    lidar_beams: int = 32
    """Simulated LiDAR beams (elevations from -30.67 to 10.67 degrees, HDL-32E-like)."""
    lidar_azimuths: int = 1800
    """Simulated LiDAR azimuth steps per revolution."""
    lidar_range: float = 70.0
    """Simulated LiDAR maximum range (m)."""
    max_depth: float = 300.0
    """Ground or objects farther than this (m) along the optical axis are rendered as sky."""
    ground_slab: float = 0.2
    """Ground solids are slabs ``(top - ground_slab, top]``; with 0.2 the road (top 0) and the
    sidewalk (top 0.15) both fill z index 2 of the Occ3D grid and nothing else."""
    samples_per_axis: int = 3
    """Voxel labels: sub-samples per axis per voxel (majority of the solid samples; a voxel is
    occupied when any sample is inside a solid)."""
    val_every: int = 4
    """Frames with ``index % val_every == val_every - 1`` go to the val split, the others to train."""
    jpeg_quality: int = 92
    """JPEG quality of the written images."""
    simulate_fm: bool = True
    """Write ``depth/sim`` and ``semantics/sim`` from the simulated foundation model."""
    fm: FMConfig = field(default_factory=FMConfig)
    """Simulated foundation model parameters."""
    scene_layouts: tuple = ()
    """Per-scene layout overrides: empty (every scene takes the fields above), or one dict per scene
    of :data:`LAYOUT_FIELDS` values (seed, road shape, spacing, traffic) that replace the fields above
    for that scene's layout, agents and ego path. The simulated foundation model, the tokens and the
    rendering keep the master fields."""

    def __post_init__(self):
        if isinstance(self.fm, dict):
            self.fm = fm_from_dict(self.fm)
        for name in ('image_hw', 'map_hw'):
            hw = tuple(int(v) for v in getattr(self, name))
            if len(hw) != 2 or min(hw) < 8:
                raise ValueError(f'{name} must be (height, width) >= 8, got {getattr(self, name)!r}')
            setattr(self, name, hw)
        if self.num_frames < 1 or self.num_scenes < 1:
            raise ValueError('num_frames and num_scenes must be >= 1')
        self.cameras = tuple(self.cameras)
        self.ground_profile = tuple(tuple(b) for b in self.ground_profile)
        self.scene_layouts = tuple(dict(d) for d in self.scene_layouts)
        if self.scene_layouts and len(self.scene_layouts) != self.num_scenes:
            raise ValueError(f'scene_layouts has {len(self.scene_layouts)} entries for {self.num_scenes} scenes; '
                             'give one per scene or none')
        for i, d in enumerate(self.scene_layouts):
            bad = sorted(set(d) - set(LAYOUT_FIELDS))
            if bad:
                raise KeyError(f'scene_layouts[{i}]: keys {bad} are not layout fields; known: {list(LAYOUT_FIELDS)}')

    def scene_config(self, index: int) -> SyntheticConfig:
        """The config that draws scene ``index``: this one with ``scene_layouts[index]`` applied."""
        if not self.scene_layouts:
            return self
        return dataclasses.replace(self, scene_layouts=(), **self.scene_layouts[index])

    def to_dict(self) -> dict:
        """Plain-python (JSON-able) dict of every field (the FM fields of an optional corruption
        that is off are left out, see ``FM_OPTIONAL_FIELDS``, and so is an empty ``scene_layouts``)."""
        d = dataclasses.asdict(self)
        if not d['scene_layouts']:      # roots written before per-scene layouts existed keep their config
            del d['scene_layouts']
        for switch, names in FM_OPTIONAL_FIELDS.items():
            if not d['fm'][switch]:
                for name in names:
                    del d['fm'][name]
        return d


def fm_from_dict(d: dict, where: str = 'fm') -> FMConfig:
    known = {f.name for f in dataclasses.fields(FMConfig)}
    bad = sorted(set(d) - known)
    if bad:
        raise KeyError(f'{where}: unknown FMConfig keys {bad}; known: {sorted(known)}')
    return FMConfig(**d)


def config_from_dict(d: dict, where: str = 'config') -> SyntheticConfig:
    """Build a :class:`SyntheticConfig` from a dict; unknown keys raise ``KeyError`` naming them."""
    known = {f.name for f in dataclasses.fields(SyntheticConfig)}
    bad = sorted(set(d) - known)
    if bad:
        raise KeyError(f'{where}: unknown SyntheticConfig keys {bad}; known: {sorted(known)}')
    d = dict(d)
    if 'fm' in d and isinstance(d['fm'], dict):
        d['fm'] = fm_from_dict(d['fm'], where=f'{where}: fm')
    return SyntheticConfig(**d)


def load_config(path: str, **overrides: Any) -> SyntheticConfig:
    """Read a plain-python config file (``key = value`` lines; names starting with ``_`` are
    ignored) and apply ``overrides`` (None values are skipped).

    Raises :class:`~shelfocc.fileio.InputError` naming ``path`` when the file cannot be run
    (:func:`~shelfocc.fileio.pyconfig.run_config_file`) or its values do not make a config (an
    unknown key, a wrong type or value) or sets no key at all."""
    from shelfocc.fileio import InputError
    from shelfocc.fileio.pyconfig import run_config_file
    ns = run_config_file(path, runpy.run_path, 'synthetic-data config file')
    d = {k: v for k, v in ns.items() if not k.startswith('_') and not callable(v)
         and not isinstance(v, type(dataclasses))}
    if not d:
        raise InputError(f'{path}: the config file sets no keys (empty or cut short?); leave --config out for '
                         'the defaults')
    d.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return config_from_dict(d, where=path)
    except (KeyError, ValueError, TypeError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        raise InputError(msg if str(msg).startswith(path) else f'{path}: {msg}') from None
