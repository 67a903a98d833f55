"""Typed configuration of the label engine (steps 3 to 7 of the ShelfOcc pipeline).

Every parameter lives in a dataclass field with its documentation; config files under
``configs/labelgen/`` set them as plain Python (``temporal = True``, ``conf_filter = dict(...)``),
``--cfg-options key.sub=value`` overrides them, and the resolved config is logged at start and
recorded in every output's ``meta.json``.
"""
from __future__ import annotations

import ast
import copy
import dataclasses
import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

from shelfocc.core.classes import DYNAMIC_CLASSES
from shelfocc.core.grid import OCC3D_RANGE, OCC3D_VOXEL_SIZE, VoxelGrid
from shelfocc.labelgen.conf_filter_config import ConfFilterConfig
from shelfocc.labelgen.input_config import InputConfig
from shelfocc.labelgen.target import DEFAULT_PRESET, PRESETS, TargetConfig, apply_preset, preset_of
from shelfocc.labelgen.tracking_config import TrackingConfig

#: the static fusions of ``conf_filter.static_fusion``
STATIC_FUSIONS = ('raycount', 'tsdf')


@dataclass
class DepthEdgeConfig:
    """Flying-pixel rejection at depth discontinuities."""
    #: Reject a pixel when ``max |d - d_nb| / d`` over its 3x3 neighbourhood exceeds this.
    rel_threshold: float = 0.1
    #: Which points the rejection applies to: ``'all'``, ``'dynamic'`` or ``'none'``.
    apply_to: str = 'dynamic'
    #: ``'both'`` sides of a jump go (0.1.0), or only the ``'far'`` (occluded) side: a pixel with a nearer
    #: neighbour; the occluding surface keeps its silhouette, and the pixels that straddle the jump or bled
    #: onto the background (they lie behind it) go (``core/fusion.depth_edge_mask``). The suite: better on
    #: every profile.
    side: str = 'far'
    #: Neighbourhood radius (px) of the test.
    radius: int = 1
    #: Also reject isolated spikes: pixels nearer than every neighbour by more than the threshold.
    spikes: bool = False


@dataclass
class DynamicConfig:
    """Step 5: per-frame dynamic points and their single-frame cleaning."""
    enabled: bool = True
    #: Classes treated as dynamic (re-introduced per frame from that frame's cameras only).
    classes: tuple = DYNAMIC_CLASSES
    #: Drop dynamic-class pixels within this many pixels of a different label (label bleeding). 0 since
    #: the far-side depth-edge test drops the bled pixels that lie behind the object; erosion also took
    #: true silhouettes (small objects whole), 4.6 mIoU15 on clean input (0.1.0: 1).
    erode_px: int = 0
    #: Use the frame's own rays (all its cameras, so overlapping cameras check each other): drop dynamic points
    #: in voxels the frame's rays pass through more than ``pass_ratio`` times as often as they end there (same
    #: bands as the static filter). Flying points in front of and behind objects go.
    ray_evidence: bool = True
    #: With ``ray_evidence``: the static filter's sub-voxel test (``conf_filter.subvoxel_div``) on the frame's
    #: dynamic points, so a ray that skims an object's border voxel outside the sub-cells its points fill is
    #: no evidence against it. Without it (0.1.0's test) the object borders, which the objects only partly fill,
    #: lose more voxels than the flying points (4.5 mIoU15 on the suite's clean case; see README).
    ray_evidence_subvoxel: bool = True
    #: Keep dynamic points in voxels with ``passes <= pass_ratio * hits`` of the frame's rays (bands as in
    #: ``conf_filter``): the static filter's literal rule, which the sub-voxel test makes safe on object borders
    #: (0.1.0: 3, for the voxel-level test).
    pass_ratio: float = 1.0
    #: Subsample the frame's rays by this stride per image axis for the ray evidence.
    ray_stride: int = 2
    #: Voxels with fewer dynamic points of one frame are dropped: the guard against single flying or bled
    #: points now that the far-side edge test replaces erosion (1 costs 1.7 mIoU15 on the suite's mean). A count
    #: for maps of ``inputs.point_floor_reference_px`` pixels (225 x 400), scaled on other sizes (4 at 450 x 800).
    min_points: int = 2


@dataclass
class MotionConfig:
    """Motion-aware split of the dynamic classes (``core/motion.py``): each dynamic-class object of each
    frame (an instance mask of the segmenter where the semantic cache has instance maps, else a 26-connected
    component of the frame's dynamic voxels) is scored against the other frames' rays, on the
    ``dynamic.ray_stride`` lattice, with the static filter's bands. Objects judged stationary (parked cars,
    a waiting truck) leave the per-frame path: they join the static points of the sequence with their class,
    so the static accumulation, filter and density apply to them. The rest stay per frame.
    Opt-in (``--motion-split``): on the robustness suite it lifts the dynamic classes on every synthetic case
    and on the noisy real-geometry case, but on the clean real-geometry case it fuses two cars creeping along
    their lane (slower than their length per second: their sides are hit again wherever they still are, the
    aperture problem of local evidence) into smeared static objects; see the README.
    ``enabled=False`` (``--no-motion-split``) is the paper's per-frame handling."""
    enabled: bool = False
    #: Stationary when the mean over the object's points of ``h / (h + p)`` (other frames' dynamic hits and all
    #: frames' passes in the point's voxel) reaches this: about 1 for a stationary object, 0 for one that moved.
    min_score: float = 0.2
    #: ... and at least this share of the object's points lie in voxels with some evidence (``h + p > 0``) ...
    min_evidence: float = 0.5
    #: ... and at least this many other frames have dynamic points in one of its voxels.
    min_frames: int = 2
    #: Hits of frames closer in time than this (s) do not count: a slow, long object (a bus at 8 m/s is 11.5 m
    #: long) still covers part of its place a frame later. Physical, not noise-dependent: the time in which a
    #: moving road user leaves a place the size of itself.
    min_gap_s: float = 1.0
    #: How the other frames' evidence makes the score. ``'frames'``: each other frame at least ``min_gap_s``
    #: away whose evidence covers ``min_evidence`` of the object's points votes with its ratio ``H / (H + P)``
    #: (its hits and passes summed over the object's points), and the score is the median vote
    #: (:func:`~shelfocc.core.motion.frame_votes`): stationary when most frames that saw its place saw it
    #: occupied. ``'pooled'`` (the split's score before it): the mean over the object's points of
    #: ``h / (h + p)`` with every other frame's hits and passes summed
    #: (:func:`~shelfocc.core.motion.instance_evidence`); there an object moving slower than its length per
    #: ``min_gap_s`` (the suite's 11.5 m bus at 8 m/s) still covers part of its place in the frames next to
    #: its own, and their many hits outweigh the frames that see the place free, so it was fused and smeared
    #: (the suite's ``motion_split`` column against ``full`` on the clean profile in results/bench_label_quality.json
    #: of commit a691592); each frame one vote, they cannot. ``'frames'`` traverses the
    #: lattice rays a frame at a time.
    vote: str = 'frames'
    #: Hits confirm an object only from points of its own group (a parked car does not confirm the cyclist
    #: riding past it; a car named truck in another frame does); a dynamic class in no group is its own group.
    #: Classes the configured class list lacks are left out.
    class_groups: tuple = (('car', 'truck', 'bus', 'trailer', 'construction_vehicle'), ('bicycle', 'motorcycle'),
                           ('pedestrian',))
    #: Use the segmenter's instance maps (``<stem>.inst.png`` beside each class map) where they exist.
    instance_maps: bool = True
    #: The fused objects go into each frame less what that frame's cameras see through by more than the
    #: static filter's band (``conf_filter.band_abs + band_rel * range``): an object that moved while the
    #: evidence judged it stationary (a car creeping along its own length: its side is hit again wherever it
    #: still is) leaves no smear where the frame sees free road; a parked one, which the frame's rays end on
    #: or do not reach, keeps every voxel.
    frame_clip: bool = True
    #: The fused objects' points also drive the depth self-calibration (``calibration``). Off: the objects are
    #: judged stationary, not known to be (a mover fused by mistake would pull the multi-view consensus), and
    #: the consensus of the static classes scales every image; on the suite, with them the static classes lost
    #: IoU against the per-frame handling, which leaves the calibration to the static classes.
    calibrate_on_objects: bool = False


@dataclass
class GroundConfig:
    """Height-field prior of the static ground (``core/ground.py: snap_to_column_median``): after the
    static fusion, the points of ``classes`` in each voxel-sized global column take the median height of
    the column's ground points (those within ``max_offset`` of it), so that depth noise does not thicken
    the ground by a layer. The prior is the scene's structure (the ground is a height field), not its noise:
    on exact depths it changes nothing the grid resolves."""
    snap: bool = True
    classes: tuple = ('driveable_surface', 'other_flat', 'sidewalk', 'terrain')
    max_offset: float = 0.8


@dataclass
class VotingConfig:
    """Step 6: per-voxel majority vote with minority-class priority (rule in core/voting.py).

    The first class of ``priority`` holding at least ``priority_min_share`` of a voxel's points
    wins; otherwise the weighted majority ``argmax_c (count_c * weight_c)`` does (ties: larger
    weight, then lower id). A voxel needs ``min_points`` points.
    """
    #: Minority classes, highest priority first.
    priority: tuple = ('pedestrian', 'bicycle', 'motorcycle', 'traffic_cone', 'barrier')
    priority_min_share: float = 0.2
    #: Per-class weights of the majority step by name; classes not listed weigh 1.
    class_weights: dict = field(default_factory=dict)
    min_points: int = 1


@dataclass
class CalibrationConfig:
    """Depth self-calibration (core/selfcal.py): a depth scale factor per image from the multi-view
    consensus of the scene (group) being labelled, applied before the static fusion and the dynamic points.

    A pilot truncated signed distance is fused from every ``pilot_stride``-th ray; each image's factor is
    ``1 + median`` of the relative along-ray offsets of its static end points to the fused surface;
    ``iterations`` rounds (each re-fuses with the corrected depths); the images' median factor stays 1.
    A factor is applied where it moves the image's median end point by half a voxel or more and the two
    image halves' first-round offsets agree in sign. Factors are recorded in the stats.
    """
    depth_scale: bool = True
    iterations: int = 4
    pilot_stride: int = 8
    #: images with fewer end points near the fused surface keep factor 1
    min_rays: int = 200
    #: factors are clipped to [1 - max_dev, 1 + max_dev]
    max_dev: float = 0.25
    #: end points whose ray meets the surface (normal from the depth map) at a cosine below this give no
    #: offset: the along-ray distance of a grazing ray is ill-conditioned
    min_cos: float = 0.25


@dataclass
class VisibilityConfig:
    """Step 7: camera visibility by casting from the frame's cameras to every voxel centre."""
    enabled: bool = True


@dataclass
class EngineConfig:
    """The whole label engine."""
    #: Output grid in each keyframe's ego frame: Occ3D-nuScenes (``target.preset`` sets another).
    pc_range: tuple = OCC3D_RANGE
    voxel_size: float = OCC3D_VOXEL_SIZE
    #: Output class list (labelgen/target.py).
    target: TargetConfig = field(default_factory=TargetConfig)
    #: Accumulate static points over all frames of a scene (False: each frame on its own).
    temporal: bool = True
    inputs: InputConfig = field(default_factory=InputConfig)
    depth_edges: DepthEdgeConfig = field(default_factory=DepthEdgeConfig)
    conf_filter: ConfFilterConfig = field(default_factory=ConfFilterConfig)
    dynamic: DynamicConfig = field(default_factory=DynamicConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    voting: VotingConfig = field(default_factory=VotingConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    visibility: VisibilityConfig = field(default_factory=VisibilityConfig)
    #: What ``mask_lidar`` holds: ``'camera'`` (a copy of the camera mask) or ``'observed'`` (every
    #: voxel some ray of the frame passed or ended in).
    mask_lidar: str = 'camera'

    def validate(self) -> EngineConfig:
        if self.target.preset not in PRESETS:
            raise ValueError(f'target.preset: unknown preset {self.target.preset!r}; presets: {", ".join(PRESETS)}')
        try:
            known = set(self.target.class_set().semantic_names)
            VoxelGrid(self.pc_range, self.voxel_size)
        except (TypeError, ValueError) as e:
            raise ValueError(f'target / pc_range / voxel_size: {e}') from None
        self.target.class_names = tuple(self.target.class_names)
        for key, names in (('dynamic.classes', self.dynamic.classes), ('voting.priority', self.voting.priority),
                           ('ground.classes', self.ground.classes)):
            unknown = set(names) - known
            if unknown:
                raise ValueError(f'{key}: unknown classes {sorted(unknown)} for the {self.target.preset} class list')
        self.voting.priority = tuple(self.voting.priority)
        self.ground.classes = tuple(self.ground.classes)
        if not self.ground.max_offset >= 0:
            raise ValueError('ground.max_offset must be >= 0')
        for key, table in (('voting.class_weights', self.voting.class_weights),
                           ('conf_filter.class_pass_ratio', self.conf_filter.class_pass_ratio)):
            unknown = set(table) - known
            if unknown:
                raise ValueError(f'{key}: unknown classes {sorted(unknown)} for the {self.target.preset} class list')
            if any(not w > 0 for w in table.values()):
                raise ValueError(f'{key}: values must be positive')
        if self.depth_edges.apply_to not in ('all', 'dynamic', 'none'):
            raise ValueError(f'depth_edges.apply_to must be all|dynamic|none, got {self.depth_edges.apply_to!r}')
        if self.conf_filter.subvoxel_div not in (0, 2, 3, 4):
            raise ValueError('conf_filter.subvoxel_div must be 0 (off), 2, 3 or 4, got '
                             f'{self.conf_filter.subvoxel_div}')
        if int(self.conf_filter.subvoxel_dilate) < 0:
            raise ValueError(f'conf_filter.subvoxel_dilate must be >= 0, got {self.conf_filter.subvoxel_dilate}')
        if self.conf_filter.front_at not in ('voxel', 'point'):
            raise ValueError(f'conf_filter.front_at must be voxel|point, got {self.conf_filter.front_at!r}')
        if self.depth_edges.side not in ('both', 'far'):
            raise ValueError(f'depth_edges.side must be both|far, got {self.depth_edges.side!r}')
        if int(self.depth_edges.radius) < 1:
            raise ValueError(f'depth_edges.radius must be >= 1, got {self.depth_edges.radius}')
        if self.conf_filter.static_fusion not in STATIC_FUSIONS:
            raise ValueError(f'conf_filter.static_fusion must be {"|".join(STATIC_FUSIONS)}, '
                             f'got {self.conf_filter.static_fusion!r}')
        if not (self.conf_filter.tsdf_sigmas > 0 and int(self.conf_filter.tsdf_pilot_stride) >= 1):
            raise ValueError('conf_filter: need tsdf_sigmas > 0 and tsdf_pilot_stride >= 1')
        if not (self.conf_filter.front_voxels > 0 and int(self.conf_filter.front_stride) >= 1):
            raise ValueError('conf_filter: need front_voxels > 0 and front_stride >= 1')
        if not self.conf_filter.band_sigmas > 0:
            raise ValueError('conf_filter: need band_sigmas > 0')
        if self.conf_filter.grazing_sigmas is not None and not self.conf_filter.grazing_sigmas >= 0:
            raise ValueError('conf_filter: need grazing_sigmas >= 0 (or None)')
        cal = self.calibration
        if not (int(cal.iterations) >= 1 and int(cal.pilot_stride) >= 1 and int(cal.min_rays) >= 1
                and 0 < cal.max_dev < 1 and 0 <= cal.min_cos <= 1):
            raise ValueError('calibration: need iterations >= 1, pilot_stride >= 1, min_rays >= 1, 0 < max_dev < 1, '
                             '0 <= min_cos <= 1')
        mo = self.motion
        if mo.vote not in ('pooled', 'frames'):
            raise ValueError(f'motion.vote must be pooled|frames, got {mo.vote!r}')
        # classes the configured list lacks drop out of the groups (the default names nuScenes' vehicles)
        mo.class_groups = tuple(g for g in (tuple(c for c in g if c in known) for g in mo.class_groups) if g)
        grouped = [c for g in mo.class_groups for c in g]
        if len(grouped) != len(set(grouped)):
            raise ValueError(f'motion.class_groups: a class in more than one group: {mo.class_groups}')
        if not (0 <= mo.min_score <= 1 and 0 <= mo.min_evidence <= 1 and mo.min_frames >= 0
                and mo.min_gap_s >= 0):
            raise ValueError('motion: need 0 <= min_score <= 1, 0 <= min_evidence <= 1, min_frames >= 0, '
                             'min_gap_s >= 0')
        self.tracking.validate()
        if self.mask_lidar not in ('camera', 'observed'):
            raise ValueError(f'mask_lidar must be camera|observed, got {self.mask_lidar!r}')
        for key in ('pilot_reference_rays', 'point_floor_reference_px'):
            if int(getattr(self.inputs, key)) < 0:
                raise ValueError(f'inputs.{key} must be >= 0, got {getattr(self.inputs, key)}')
        if not 0 < self.inputs.min_depth < self.inputs.max_depth:
            raise ValueError('inputs: need 0 < min_depth < max_depth')
        if self.conf_filter.min_points < 0 or self.dynamic.min_points < 0:
            raise ValueError('conf_filter.min_points and dynamic.min_points must be >= 0')
        gmp = self.conf_filter.ground_min_points
        if gmp is not None and (isinstance(gmp, bool) or not isinstance(gmp, int) or gmp < 0):
            raise ValueError(f'conf_filter.ground_min_points must be None or an int >= 0, got {gmp!r}')
        self.dynamic.classes = tuple(self.dynamic.classes)
        self.pc_range = tuple(float(v) for v in self.pc_range)
        return self

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


#: Options added after 0.1.0 that leave the 0.1.0 computation as it was at these values: they enter the
#: configuration hash only when they differ, so label folders (and their resume) stay valid across the
#: upgrade. The tsdf parameters have no effect unless ``static_fusion`` is ``'tsdf'`` (or, for the pilot
#: stride, ``band_from_noise``); ``band_sigmas`` and ``grazing_sigmas`` none unless ``band_from_noise``.
_HASH_NEUTRAL = {('conf_filter', 'static_fusion'): 'raycount', ('conf_filter', 'band_from_noise'): False,
                 ('inputs', 'pilot_reference_rays'): 0, ('inputs', 'point_floor_reference_px'): 0,
                 ('depth_edges', 'side'): 'both', ('depth_edges', 'radius'): 1, ('depth_edges', 'spikes'): False,
                 ('conf_filter', 'subvoxel_div'): 0,
                 ('conf_filter', 'band_sigmas'): 2.0, ('conf_filter', 'grazing_sigmas'): None,
                 ('dynamic', 'ray_evidence_subvoxel'): False, ('conf_filter', 'ground_min_points'): None}
_TSDF_ONLY = (('conf_filter', 'tsdf_sigmas'), ('conf_filter', 'tsdf_pilot_stride'))
_BAND_FROM_NOISE_ONLY = (('conf_filter', 'band_sigmas'), ('conf_filter', 'grazing_sigmas'))


def hashed_dict(cfg: EngineConfig) -> dict:
    """The part of ``cfg.to_dict()`` that determines the labels (see :data:`_HASH_NEUTRAL`)."""
    d = cfg.to_dict()
    drop = [k for k, v in _HASH_NEUTRAL.items() if d[k[0]][k[1]] == v]
    cf = d['conf_filter']
    if not (d['calibration']['depth_scale'] or cf['front_test'] or cf['static_fusion'] == 'tsdf'
            or cf['band_from_noise']) and ('inputs', 'pilot_reference_rays') not in drop:
        drop.append(('inputs', 'pilot_reference_rays'))  # no pilot runs: their strides do nothing
    if not (d['dynamic']['enabled'] and d['dynamic']['min_points'] > 1) and ('inputs', 'point_floor_reference_px') \
            not in drop:
        drop.append(('inputs', 'point_floor_reference_px'))  # no dynamic floor: its scaling does nothing
    if d['conf_filter']['static_fusion'] != 'tsdf':
        drop += [k for k in _TSDF_ONLY if not (d['conf_filter']['band_from_noise']
                                                and k[1] == 'tsdf_pilot_stride')]
    if not d['conf_filter']['band_from_noise']:
        drop += [k for k in _BAND_FROM_NOISE_ONLY if k not in drop]
    if not d['conf_filter']['subvoxel_div']:  # added after 0.1.0; off leaves the 0.1.0 computation
        drop += [('conf_filter', 'subvoxel_dilate')]
    if not d['conf_filter']['front_test']:  # added after 0.1.0; off leaves the 0.1.0 computation
        drop += [('conf_filter', k) for k in ('front_test', 'front_voxels', 'front_stride', 'front_at')]
    elif d['conf_filter']['front_at'] == 'voxel':
        drop += [('conf_filter', 'front_at')]
    for section, key in drop:
        d[section].pop(key)
    if not d['calibration']['depth_scale']:  # added after 0.1.0; off leaves the 0.1.0 computation
        d.pop('calibration')
    if not d['ground']['snap']:  # likewise
        d.pop('ground')
    if d['target'] == json.loads(json.dumps(dataclasses.asdict(TargetConfig()))):
        d.pop('target')  # added with the presets; the default (Occ3D-nuScenes) keeps the hash it had
    if not (d['motion']['enabled'] and d['dynamic']['enabled'] and d['temporal']):  # likewise; no effect then
        d.pop('motion')
    if not (d['tracking']['enabled'] and d['dynamic']['enabled'] and d['temporal']):  # likewise
        d.pop('tracking')
    return d


def config_hash(cfg: EngineConfig) -> str:
    """12-hex-digit hash of what determines the labels of ``cfg`` (:func:`hashed_dict`)."""
    return hashlib.sha1(json.dumps(hashed_dict(cfg), sort_keys=True).encode()).hexdigest()[:12]


def _merge(dc, values: dict, path: str):
    """Set dataclass fields from a nested dict, refusing unknown keys."""
    names = {f.name: f for f in dataclasses.fields(dc)}
    for key, val in values.items():
        if key not in names:
            raise KeyError(f'unknown config key {path}{key!r}; known: {", ".join(names)}')
        cur = getattr(dc, key)
        if dataclasses.is_dataclass(cur):
            if not isinstance(val, dict):
                raise TypeError(f'config key {path}{key} needs a dict, got {type(val).__name__}')
            _merge(cur, val, f'{path}{key}.')
        elif isinstance(cur, dict) and isinstance(val, dict):
            cur.update(val)
        else:
            setattr(dc, key, copy.deepcopy(val))


def parse_cfg_options(options: Sequence[str] | None) -> dict:
    """``['a.b=1', 'c=[1,2]']`` -> nested dict; values are Python literals, else strings."""
    out: dict = {}
    for opt in options or []:
        if '=' not in opt:
            raise ValueError(f'--cfg-options entry {opt!r} is not key=value')
        key, raw = opt.split('=', 1)
        try:
            val = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            val = {'true': True, 'false': False, 'none': None}.get(raw.lower(), raw)
        node = out
        parts = key.strip().split('.')
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = val
    return out


def read_config_file(path: str) -> dict:
    """Read a plain-Python config file (top-level ``name = value``); ``_base_`` files are merged first."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f'config file not found: {path}')
    ns: dict = {}
    with open(path) as f:
        code = compile(f.read(), path, 'exec')
    exec(code, {'__file__': path}, ns)  # noqa: S102 - trusted user config, as in mmengine
    base = ns.pop('_base_', None)
    values: dict = {}
    for b in ([base] if isinstance(base, str) else (base or [])):
        values = merge_overrides(values, read_config_file(os.path.join(os.path.dirname(path), b)))
    own = {k: v for k, v in ns.items() if not k.startswith('_') and not callable(v)
           and not isinstance(v, type(os))}
    return merge_overrides(values, own)


def merge_overrides(a: dict, b: dict) -> dict:
    """Nested override dicts: ``a`` updated with ``b``, nested dicts merged (neither is changed)."""
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = merge_overrides(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            else copy.deepcopy(v)
    return out


def build_config(config_file: str | None = None, overrides: dict | None = None) -> EngineConfig:
    """An :class:`EngineConfig` from defaults, the preset ``target.preset`` names (in the file or the
    overrides; labelgen/target.py), an optional file and override dicts (in that order)."""
    cfg = EngineConfig()
    file_values = read_config_file(config_file) if config_file else {}
    preset = preset_of(file_values, overrides)  # the preset's values first (labelgen/target.py)
    if preset != DEFAULT_PRESET:
        apply_preset(cfg, preset)
    if file_values:
        _merge(cfg, file_values, '')
    if overrides:
        _merge(cfg, overrides, '')
    return cfg.validate()
