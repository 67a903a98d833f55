"""Sanity checks of an info file's geometry: the mistakes that silently ruin labels.

Each check works on the numbers of the info file alone (``tools/check_data.py`` adds image files
and figures) and returns :class:`Finding` records, warnings with the numbers that triggered them:

* **rig**: every camera's 'down' axis (OpenCV y) in the ego frame against ego -z (upside down?),
  its optical axis (OpenCV z) against the direction of its mount from the rig's centre (looking
  into the rig?), camera centres of the other cameras that project into its image (a camera that
  sees the rig is looking backwards), its heading against the heading its name implies
  (``FRONT``, ``BACK``/``REAR``, ``LEFT``, ``RIGHT``: swapped mounts), principal point and aspect.
  OpenGL camera matrices given as OpenCV fail the first three together.
* **ground**: the ego origin must be on the road (nuScenes, Occ3D): with the cameras mounted
  ``camera_height`` above the road, the road lies at ``median camera z - camera_height`` in the ego
  frame, which must fall in the grid's lowest layers (``road_z_range``).
* **motion** (frames of a scene in timestamp order, as the engine takes them): consecutive ego
  poses move along ego +x, not sideways or backwards; speeds are plausible for a metric world;
  the ego z axis is the world's up (the engine's ground prior works in vertical global columns).
* **time**: timestamps increase in file order and along ``prev``/``next``; camera timestamps are
  near their frame's; per-camera ego poses differ from the frame's by no more than the motion
  between their timestamps allows.

Thresholds are :class:`CheckConfig` fields; on real nuScenes infos no check warns.
"""
from __future__ import annotations

import math
import re
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from shelfocc.core.grid import OCC3D_GRID, VoxelGrid

DIRECTION_WORDS = {'front': (1.0, 0.0), 'forward': (1.0, 0.0), 'fwd': (1.0, 0.0), 'back': (-1.0, 0.0),
                   'rear': (-1.0, 0.0), 'left': (0.0, 1.0), 'right': (0.0, -1.0)}


@dataclass
class CheckConfig:
    """Thresholds of the checks (all angles in degrees, distances in metres, times in seconds)."""

    camera_height: float = 1.55
    """Assumed mounting height of the cameras above the road (nuScenes: 1.51 to 1.59; a truck's are higher)."""
    road_z_range: tuple = (-0.8, 0.6)
    """Where the implied road may lie in the ego frame: the grid's layers 0..3 (Occ3D: road at z ~ 0, layer 2),
    at least half a voxel above the grid's floor at -1 m."""
    down_max_deg: float = 70.0
    """A camera's 'down' axis may be this far from ego -z (pitched or rolled cameras)."""
    outward_max_deg: float = 110.0
    """A camera's horizontal heading may be this far from the direction of its mount from the rig's centre."""
    name_max_deg: float = 60.0
    """A camera's heading may be this far from the heading its name implies (FRONT_LEFT: 45)."""
    sideways_max_deg: float = 30.0
    """A step between consecutive frames may point this far from ego +x (more: sideways; over 150: backwards)."""
    min_step: float = 0.5
    """Steps shorter than this (standing still, creeping) are not checked for direction."""
    max_speed: float = 45.0
    """A faster ego (m/s) means a non-metric world or timestamps in the wrong unit."""
    max_tilt_deg: float = 12.0
    """The ego z axis may be this far from the world's z axis."""
    max_camera_dt: float = 0.25
    """A camera's timestamp may be this far from its frame's."""
    pose_tol: float = 0.15
    """A per-camera ego pose may differ from the frame's by this plus 1.5 x the motion in between."""
    grid: VoxelGrid = field(default_factory=lambda: OCC3D_GRID)


@dataclass
class Finding:
    """One result: ``level`` 'warn' (something is off) or 'info'; ``values`` hold the numbers."""
    check: str
    level: str
    where: str
    message: str
    values: dict = field(default_factory=dict)


@dataclass
class CameraRec:
    name: str
    cam2ego: np.ndarray
    cam2img: np.ndarray
    ego2global: np.ndarray | None
    timestamp: float | None
    width: int | None
    height: int | None
    img_path: str


@dataclass
class FrameRec:
    index: int                #: position in data_list
    token: str
    scene: str
    timestamp: float          #: seconds
    ego2global: np.ndarray
    cameras: dict
    prev: str = ''
    next: str = ''


def _seconds(ts) -> float | None:
    """Seconds of a timestamp given in seconds or microseconds (values above 1e11 are microseconds)."""
    if ts is None:
        return None
    ts = float(ts)
    return ts * 1e-6 if abs(ts) > 1e11 else ts


def _quat(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _pose(rot, trans) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _quat(rot)
    m[:3, 3] = trans
    return m


def _matrix(value, shape: tuple | None, where: str) -> np.ndarray:
    """``value`` as a finite float64 matrix of ``shape`` (None: at least 3x3); ValueError naming ``where``."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f'{where}: not a numeric matrix ({value!r:.60})') from None
    ok = m.shape == shape if shape else (m.ndim == 2 and min(m.shape) >= 3)
    if not ok or not np.isfinite(m).all():
        raise ValueError(f'{where}: expected a finite {"x".join(map(str, shape)) if shape else "3x3"} matrix, '
                         f'got shape {m.shape}')
    return m


def normalize_infos(infos: Sequence[dict]) -> list[FrameRec]:
    """Frames of v2 infos (``images`` with ``cam2ego``) or BEVDet/mmdet3d 0.x infos (``cams`` with
    ``sensor2ego_*`` quaternions, w first); raises ``ValueError`` naming the entry otherwise."""
    out = []
    for i, info in enumerate(infos):
        if not isinstance(info, dict):
            raise ValueError(f'data_list[{i}]: a {type(info).__name__}, not an info dict')
        scene = str(info.get('scene_name') or info.get('scene_token') or '(scene)')
        cams = OrderedDict()
        if 'images' in info:
            e2g = _matrix(info['ego2global'], (4, 4), f'data_list[{i}] ego2global')
            if not isinstance(info['images'], dict):
                raise ValueError(f'data_list[{i}]: images must be a dict of cameras')
            for name, ci in info['images'].items():
                w = f'data_list[{i}] images[{name!r}]'
                if not isinstance(ci, dict):
                    raise ValueError(f'{w}: a {type(ci).__name__}, not a camera dict')
                k = _matrix(ci['cam2img'], None, f'{w} cam2img')[:3, :3]
                cams[name] = CameraRec(name, _matrix(ci['cam2ego'], (4, 4), f'{w} cam2ego'), k,
                                       _matrix(ci['ego2global'], (4, 4), f'{w} ego2global') if 'ego2global' in ci
                                       else None,
                                       _seconds(ci.get('timestamp')), ci.get('width'), ci.get('height'),
                                       str(ci.get('img_path', '')))
        elif 'cams' in info:
            e2g = _pose(info['ego2global_rotation'], info['ego2global_translation'])
            for name, ci in info['cams'].items():
                cams[name] = CameraRec(name, _pose(ci['sensor2ego_rotation'], ci['sensor2ego_translation']),
                                       np.asarray(ci['cam_intrinsic'], dtype=np.float64)[:3, :3],
                                       _pose(ci['ego2global_rotation'], ci['ego2global_translation']),
                                       _seconds(ci.get('timestamp')), ci.get('width'), ci.get('height'),
                                       str(ci.get('data_path', '')))
        else:
            raise ValueError(f'data_list[{i}]: neither "images" (v2 infos) nor "cams" (BEVDet infos)')
        out.append(FrameRec(i, str(info.get('token', i)), scene, _seconds(info['timestamp']), e2g, cams,
                            str(info.get('prev') or ''), str(info.get('next') or '')))
    return out


def _deg(cos: float) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def heading_deg(vec: np.ndarray) -> float:
    """Heading of a vector's horizontal part in the ego frame (0 = +x forward, 90 = +y left)."""
    return math.degrees(math.atan2(vec[1], vec[0]))


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def name_heading(name: str) -> float | None:
    """The heading a camera name implies (``CAM_FRONT_LEFT`` -> 45), or None without direction words."""
    words = [w for w in re.split('[^a-z]+', name.lower()) if w in DIRECTION_WORDS]
    if not words:
        return None
    v = np.sum([DIRECTION_WORDS[w] for w in dict.fromkeys(words)], axis=0)
    return None if np.hypot(*v) < 1e-9 else math.degrees(math.atan2(v[1], v[0]))


def camera_table(cams: dict) -> list[dict]:
    """Per camera: position, heading and pitch of the optical axis, horizontal field of view, the angle of
    its 'down' axis from ego -z and of its heading from its mount's outward direction."""
    pos = np.array([c.cam2ego[:3, 3] for c in cams.values()])
    centre = pos[:, :2].mean(axis=0)
    rows = []
    for c in cams.values():
        fwd, down = c.cam2ego[:3, 2], c.cam2ego[:3, 1]
        out_vec = c.cam2ego[:2, 3] - centre
        outward = None
        if len(cams) > 1 and np.hypot(*out_vec) > 0.2 and np.hypot(*fwd[:2]) > 0.3:
            outward = _deg(float(np.dot(fwd[:2], out_vec) / (np.hypot(*fwd[:2]) * np.hypot(*out_vec))))
        hfov = 2 * math.degrees(math.atan2(c.width / 2.0, c.cam2img[0, 0])) if c.width else \
            2 * math.degrees(math.atan2(c.cam2img[0, 2], c.cam2img[0, 0]))
        rows.append(dict(camera=c.name, x=float(pos[len(rows), 0]), y=float(pos[len(rows), 1]),
                         z=float(pos[len(rows), 2]), heading=heading_deg(fwd),
                         pitch=math.degrees(math.asin(max(-1.0, min(1.0, fwd[2])))), hfov=hfov,
                         down_from_ego_down=_deg(-float(down[2])), from_outward=outward,
                         name_heading=name_heading(c.name)))
    return rows


def rig_findings(frame: FrameRec, cfg: CheckConfig | None = None) -> list[Finding]:
    """Camera-mount checks of one frame's rig (see the module docstring)."""
    cfg = cfg or CheckConfig()
    out = []
    where = f'scene {frame.scene}'
    for row in camera_table(frame.cameras):
        cam = row['camera']
        w = f'{where}, camera {cam}'
        if row['down_from_ego_down'] > cfg.down_max_deg:
            out.append(Finding('axes', 'warn', w, f"its 'down' axis (OpenCV y) is {row['down_from_ego_down']:.0f} "
                               f"deg from ego -z (limit {cfg.down_max_deg:.0f}): upside down? OpenGL camera axes "
                               'given as OpenCV (x right, y down, z forward)?', dict(angle=row['down_from_ego_down'])))
        if row['from_outward'] is not None and row['from_outward'] > cfg.outward_max_deg:
            out.append(Finding('axes', 'warn', w, f"it looks {row['from_outward']:.0f} deg away from the direction "
                               f"of its mount from the rig's centre (limit {cfg.outward_max_deg:.0f}): it looks into "
                               'the rig; OpenGL axes (z back) given as OpenCV (z forward)?',
                               dict(angle=row['from_outward'])))
        if row['name_heading'] is not None:
            err = _angle_diff(row['heading'], row['name_heading'])
            if err > cfg.name_max_deg:
                out.append(Finding('names', 'warn', w, f"it looks at heading {row['heading']:.0f} deg, its name "
                                   f"implies {row['name_heading']:.0f} ({err:.0f} deg off, limit "
                                   f'{cfg.name_max_deg:.0f}): cam2ego of another camera (swapped mounts)?',
                                   dict(heading=row['heading'], expected=row['name_heading'])))
    for c in frame.cameras.values():
        w = f'{where}, camera {c.name}'
        k = c.cam2img
        if c.width and c.height and not (0 < k[0, 2] < c.width and 0 < k[1, 2] < c.height):
            out.append(Finding('intrinsics', 'warn', w, f'principal point ({k[0, 2]:.1f}, {k[1, 2]:.1f}) lies '
                               f'outside the {c.width}x{c.height} image: intrinsics of another resolution?',
                               dict(cx=k[0, 2], cy=k[1, 2])))
        if abs(k[0, 0] / k[1, 1] - 1.0) > 0.1:
            out.append(Finding('intrinsics', 'warn', w, f'fx / fy = {k[0, 0] / k[1, 1]:.3f}: non-square pixels or '
                               'intrinsics of a resized image?', dict(fx=k[0, 0], fy=k[1, 1])))
        world2cam = np.linalg.inv(c.cam2ego)
        for o in frame.cameras.values():
            if o is c:
                continue
            p = world2cam[:3, :3] @ o.cam2ego[:3, 3] + world2cam[:3, 3]
            if p[2] > 0.05:
                u, v = (k @ p)[:2] / p[2]
                if 0 <= u < (c.width or 2 * k[0, 2]) and 0 <= v < (c.height or 2 * k[1, 2]):
                    out.append(Finding('centres', 'warn', w, f'the centre of camera {o.name} projects into its image '
                                       f'at ({u:.0f}, {v:.0f}), {np.linalg.norm(p):.2f} m away: it looks into the rig',
                                       dict(other=o.name, u=float(u), v=float(v))))
    return out


def ground_findings(frame: FrameRec, cfg: CheckConfig | None = None) -> list[Finding]:
    """Where the road lies in the ego frame if the cameras are ``camera_height`` above it."""
    cfg = cfg or CheckConfig()
    z = np.array([c.cam2ego[2, 3] for c in frame.cameras.values()])
    h = float(np.median(z))
    road = h - cfg.camera_height
    lo = cfg.grid.pc_range[2]
    layer = math.floor((road - lo) / cfg.grid.voxel_size)
    values = dict(median_camera_z=h, implied_road_z=road, implied_road_layer=layer,
                  camera_z_min=float(z.min()), camera_z_max=float(z.max()))
    where = f'scene {frame.scene}'
    msg = (f'cameras at ego z {z.min():.2f} to {z.max():.2f} m (median {h:.2f}); mounted {cfg.camera_height:.2f} m '
           f'above the road, the road is at ego z {road:+.2f} m, grid layer {layer}')
    if not cfg.road_z_range[0] <= road <= cfg.road_z_range[1]:
        return [Finding('ground', 'warn', where, msg + f', outside the expected {cfg.road_z_range[0]:+.1f} to '
                        f'{cfg.road_z_range[1]:+.1f} m (Occ3D: road at z ~ 0, layer 2): the ego origin must be on the '
                        'ground (or set the cameras\' real mounting height)', values)]
    return [Finding('ground', 'info', where, msg, values)]


def scenes_by_time(frames: Iterable[FrameRec]) -> OrderedDict[str, list[FrameRec]]:
    """Frames grouped by scene (first-seen order), each in timestamp order (the engine's order)."""
    out = OrderedDict()
    for f in frames:
        out.setdefault(f.scene, []).append(f)
    return OrderedDict((s, sorted(fs, key=lambda f: f.timestamp)) for s, fs in out.items())


def motion_steps(frames: Sequence[FrameRec]) -> list[dict]:
    """Per consecutive pair: ``dt``, the step in the first frame's ego frame, its length and heading."""
    out = []
    for a, b in zip(frames, frames[1:]):
        rel = np.linalg.inv(a.ego2global) @ b.ego2global
        d = rel[:3, 3]
        out.append(dict(a=a.index, b=b.index, dt=b.timestamp - a.timestamp, step=float(np.linalg.norm(d)),
                        step_xy=float(np.hypot(d[0], d[1])), heading=heading_deg(d),
                        yaw=math.degrees(math.atan2(rel[1, 0], rel[0, 0]))))
    return out


def motion_findings(frames: Sequence[FrameRec], cfg: CheckConfig | None = None) -> list[Finding]:
    """Forward motion, plausible speeds and an upright ego over one scene's frames in timestamp order."""
    cfg = cfg or CheckConfig()
    out = []
    scene = frames[0].scene
    steps = motion_steps(frames)
    moving = [s for s in steps if s['step_xy'] >= cfg.min_step]
    side = [s for s in moving if cfg.sideways_max_deg < abs(s['heading']) < 180.0 - cfg.sideways_max_deg]
    back = [s for s in moving if abs(s['heading']) >= 180.0 - cfg.sideways_max_deg]
    where = f'scene {scene}'
    if side:
        worst = min(side, key=lambda s: abs(abs(s['heading']) - 90.0))  # the most sideways
        out.append(Finding('motion', 'warn', where, f'{len(side)} of {len(moving)} steps between frames move sideways '
                           f'(worst: {worst["heading"]:+.0f} deg from ego +x, data_list[{worst["a"]}] -> '
                           f'[{worst["b"]}]): the ego x axis is not forward (ego frame rotated? camera poses used as '
                           'ego poses?)', dict(count=len(side), moving=len(moving))))
    if back:
        out.append(Finding('motion', 'warn', where, f'{len(back)} of {len(moving)} steps between frames move backwards '
                           f'(along ego -x, first: data_list[{back[0]["a"]}] -> [{back[0]["b"]}]): reversed time or '
                           'a reversed ego x axis (or the car reverses)', dict(count=len(back), moving=len(moving))))
    fast = [s for s in steps if s['dt'] > 0 and s['step'] / s['dt'] > cfg.max_speed]
    if fast:
        v = max(s['step'] / s['dt'] for s in fast)
        out.append(Finding('motion', 'warn', where, f'{len(fast)} steps faster than {cfg.max_speed:.0f} m/s (up to '
                           f'{v:.0f}): a non-metric world (SfM scale) or timestamps in the wrong unit?',
                           dict(count=len(fast), max_speed=v)))
    tilt = [_deg(float(f.ego2global[2, 2])) for f in frames]
    if max(tilt) > cfg.max_tilt_deg:
        out.append(Finding('motion', 'warn', where, f'the ego z axis is up to {max(tilt):.0f} deg from the world '
                           f'z axis (limit {cfg.max_tilt_deg:.0f}): world not z-up (the ground prior needs z up)',
                           dict(max_tilt=max(tilt))))
    if steps:
        speeds = [s['step'] / s['dt'] for s in steps if s['dt'] > 0]
        out.append(Finding('motion', 'info', where, f'{len(frames)} frames, {sum(s["step"] for s in steps):.1f} m '
                           f'driven, median speed {np.median(speeds) if speeds else float("nan"):.1f} m/s, '
                           f'{len(moving)} steps of at least {cfg.min_step} m', dict(frames=len(frames))))
    return out


def time_findings(frames: Sequence[FrameRec], cfg: CheckConfig | None = None) -> list[Finding]:
    """Timestamps over one scene's frames in file order, camera times and per-camera ego poses."""
    cfg = cfg or CheckConfig()
    out = []
    scene = frames[0].scene
    where = f'scene {scene}'
    ts = np.array([f.timestamp for f in frames])
    back = np.flatnonzero(np.diff(ts) <= 0)
    if len(back):
        out.append(Finding('time', 'warn', where, f'timestamps do not increase in file order at {len(back)} of '
                           f'{len(ts) - 1} steps (first: data_list[{frames[back[0]].index}] -> '
                           f'[{frames[back[0] + 1].index}], {ts[back[0] + 1] - ts[back[0]]:+.3f} s); the engine orders '
                           'frames by timestamp', dict(count=int(len(back)))))
    by_token = {f.token: f for f in frames}
    bad = [f for f in frames if f.next in by_token and by_token[f.next].timestamp <= f.timestamp]
    if bad:
        out.append(Finding('time', 'warn', where, f'{len(bad)} frames have a "next" frame with an earlier or equal '
                           f'timestamp (first: data_list[{bad[0].index}])', dict(count=len(bad))))
    steps = {s['a']: s for s in motion_steps(sorted(frames, key=lambda f: f.timestamp))}
    prev_of = {s['b']: s for s in steps.values()}
    worst_dt, worst_pose = (0.0, ''), (0.0, '')
    for f in frames:
        near = [s for s in (steps.get(f.index), prev_of.get(f.index)) if s and s['dt'] > 0]
        speed = max((s['step'] / s['dt'] for s in near), default=cfg.max_speed)
        for c in f.cameras.values():
            if c.timestamp is None:
                continue
            dt = abs(c.timestamp - f.timestamp)
            if dt > worst_dt[0]:
                worst_dt = (dt, f'data_list[{f.index}] camera {c.name}')
            if c.ego2global is not None:
                off = float(np.linalg.norm(c.ego2global[:3, 3] - f.ego2global[:3, 3]))
                excess = off - (cfg.pose_tol + 1.5 * speed * dt)
                if excess > worst_pose[0]:
                    worst_pose = (excess, f'data_list[{f.index}] camera {c.name}: {off:.2f} m from the frame\'s pose, '
                                  f'{dt * 1e3:.0f} ms apart at {speed:.1f} m/s')
    if worst_dt[0] > cfg.max_camera_dt:
        out.append(Finding('time', 'warn', where, f'camera timestamps up to {worst_dt[0]:.3f} s from their frame\'s '
                           f'({worst_dt[1]}; limit {cfg.max_camera_dt} s)', dict(max_dt=worst_dt[0])))
    if worst_pose[0] > 0:
        out.append(Finding('time', 'warn', where, f'a camera\'s ego pose is farther from its frame\'s than the motion '
                           f'between their timestamps explains ({worst_pose[1]})', dict(excess=worst_pose[0])))
    return out


def check_frames(frames: Sequence[FrameRec], cfg: CheckConfig | None = None) -> dict:
    """Every check over normalised frames: ``{'findings': [...], 'cameras': {scene: table}, 'warnings': n}``."""
    cfg = cfg or CheckConfig()
    findings, tables = [], OrderedDict()
    in_file_order = OrderedDict()
    for f in frames:
        in_file_order.setdefault(f.scene, []).append(f)
    for scene, by_time in scenes_by_time(frames).items():
        first = in_file_order[scene][0]
        tables[scene] = camera_table(first.cameras)
        findings += rig_findings(first, cfg) + ground_findings(first, cfg)
        rigs = {tuple(np.round(np.concatenate([c.cam2ego.ravel() for c in f.cameras.values()]), 6))
                for f in by_time if list(f.cameras) == list(first.cameras)}
        if len(rigs) > 1 or any(list(f.cameras) != list(first.cameras) for f in by_time):
            findings.append(Finding('rig', 'info', f'scene {scene}', f'the rig changes within the scene ({len(rigs)} '
                                    'variants); the checks above use its first frame'))
        findings += motion_findings(by_time, cfg) + time_findings(in_file_order[scene], cfg)
    return dict(frames=len(frames), findings=[asdict(f) for f in findings], cameras=tables,
                warnings=sum(f.level == 'warn' for f in findings), config=dict(
                    camera_height=cfg.camera_height, road_z_range=list(cfg.road_z_range)))
