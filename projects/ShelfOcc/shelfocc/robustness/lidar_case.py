"""The real-geometry case of the robustness suite: real LiDAR keyframes replayed through the cameras.

Source (read at run time from ``../shared/realdata``, never copied into the project): the 11
consecutive SurroundOcc keyframes of ``SurroundOcc/tools/generate_occupancy_with_own_data`` (real
nuScenes LIDAR_TOP scans with lidarseg labels in Occ3D order, 0 = ignore, boxes, LiDAR
calibration and ego poses) and the six-camera nuScenes rig of the mmdetection3d demo info
(``cam2img`` at 1600x900, ``cam2ego``).

What :func:`build_lidar_case` writes under ``out_dir`` (the input contract of the label engine):

* **Ego heights**: nuScenes ego poses have ``z = 0`` (their rotation holds pitch and roll), so on
  a slope consecutive keyframes' grounds miss each other by ~0.2 m here (2 m over the 11
  keyframes); :func:`ego_heights` restores the heights, which the GT and the infos both use.
* **Accumulation** (SurroundOcc-style): points of label 0 (the ego body and unlabelled returns)
  are dropped; points of the static classes of every keyframe are accumulated in the global
  frame; points of dynamic classes inside an annotated box travel with that box (box-local
  coordinates, gathered over every keyframe where the box's instance token appears and placed
  at its pose of the target keyframe); dynamic points outside any box stay in their own keyframe.
  Boxes are ``[x, y, z, w, l, h, yaw]`` in the LiDAR frame, ``z`` at the bottom, ``w`` along the
  box's own x axis (checked on the data: this reading holds the most labelled object points).
* **GT** ``gts/<scene>/<token>/labels.npz``: the accumulation of keyframe ``k`` in its ego frame,
  voxelized on the Occ3D grid (majority label per voxel, any point makes a voxel occupied);
  ``mask_camera`` by :func:`shelfocc.core.raycast.camera_visibility` from the six cameras (the
  rule of the synthetic GT); ``mask_lidar``: voxels the keyframe's own scan passed or ended in.
* **Camera maps** ``depth/gt``, ``semantics/gt`` at ``map_hw`` (default 225x400): the accumulation
  projected into each camera (cameras placed at the keyframe's LiDAR ego pose), each point a disc
  of ``splat_radius`` metres (0.1), z-buffered: ground-class points are horizontal discs of 0.2 m
  (each pixel gets the depth of its ray's intersection with the point's horizontal plane), the others
  fronto-parallel discs of constant depth; gaps between the LiDAR rings stay empty. Points seen
  through gaps of a nearer surface are removed (a second z-buffer with discs twice as large: a
  pixel more than 15 % + 0.3 m behind it is dropped) and small holes are filled from their
  neighbours. Empty pixels are "sky": depth 0,
  label 255.
* **Noisy maps** ``depth/<profile>``, ``semantics/<profile>``: the perfect maps through the
  simulated foundation model (:func:`shelfocc.synthetic.fm.simulate_fm`) with a named profile,
  run on the map with the ring gaps closed and re-emptied after (:func:`noisy_maps`).

The root is a function of the parameters and the source files; ``meta.json`` is written last and
a complete root with the same parameters is reused.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle

import numpy as np

from shelfocc import fileio as sio
from shelfocc.core.classes import CLASS_TO_ID, DYNAMIC_CLASSES, FREE, IGNORE, class_ids
from shelfocc.core.geometry import scale_intrinsics
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.robustness.lidar_render import SPLAT_RADIUS, close_gaps, render_points
from shelfocc.synthetic.config import FMConfig

logger = logging.getLogger(__name__)

SURROUNDOCC_DIR = os.path.join('SurroundOcc', 'tools', 'generate_occupancy_with_own_data')
RIG_INFO = os.path.join('mmdetection3d', 'demo', 'data', 'nuscenes', 'n015-2018-07-24-11-22-45+0800.pkl')
SCENE = 'surroundocc-0000'
INFO_FILE = os.path.join('infos', 'lidar_case_infos.pkl')
CASE_VERSION = '3'
#: :func:`pin_parked_boxes`: a box that moves less than this over the keyframes (m), and less than the step
#: between two of them, is a parked object's jittering annotation
PARKED_MAX_DISP, PARKED_MAX_STEP = 1.0, 0.5
CAMERAS = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
IMAGE_HW = (900, 1600)
DYNAMIC_IDS = tuple(class_ids(DYNAMIC_CLASSES))


def default_realdata() -> str:
    """``$SHELFOCC_REALDATA``, else ``../shared/realdata`` beside the repository root."""
    env = os.environ.get('SHELFOCC_REALDATA')
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(here))))
    return os.path.join(os.path.dirname(repo), 'shared', 'realdata')


def available(realdata: str | None = None) -> bool:
    """True when the SurroundOcc keyframes and the camera rig are present."""
    root = realdata or default_realdata()
    return (os.path.isdir(os.path.join(root, SURROUNDOCC_DIR, 'pc_seman'))
            and os.path.isfile(os.path.join(root, RIG_INFO)))


def _quat(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _pose(rec) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _quat(rec['rotation'])
    m[:3, 3] = rec['translation']
    return m


def _tf(m, p):
    return p @ m[:3, :3].T + m[:3, 3]


def load_keyframes(realdata: str | None = None) -> list:
    """The SurroundOcc keyframes in time order: dicts with ``points`` (N, 3) LiDAR frame,
    ``labels`` (N,) uint8 (0 = ignore), ``lidar2ego``, ``ego2global`` (4, 4), ``timestamp`` (us),
    ``token``, ``boxes`` (M, 7), ``box_tokens`` (M,), ``box_classes`` (M,)."""
    base = os.path.join(realdata or default_realdata(), SURROUNDOCC_DIR)
    n = len([f for f in os.listdir(os.path.join(base, 'pc_seman')) if f.endswith('.npy')])
    frames = []
    for i in range(n):
        ps = np.load(os.path.join(base, 'pc_seman', f'pc_seman_{i}.npy'))
        calib = np.load(os.path.join(base, 'calib', f'lidar_calibrated_sensor{i}.npy'), allow_pickle=True).item()
        pose = np.load(os.path.join(base, 'pose', f'lidar_ego_pose{i}.npy'), allow_pickle=True).item()
        boxes = np.load(os.path.join(base, 'bbox', f'bbox{i}.npy'), allow_pickle=True).astype(np.float64)
        frames.append(dict(
            points=ps[:, :3].astype(np.float64), labels=ps[:, 3].astype(np.uint8), lidar2ego=_pose(calib),
            ego2global=_pose(pose), timestamp=int(pose['timestamp']), token=str(pose['token']),
            boxes=boxes.reshape(-1, 7),
            box_tokens=np.load(os.path.join(base, 'bbox', f'boxes_token{i}.npy'), allow_pickle=True).astype(str),
            box_classes=np.load(os.path.join(base, 'bbox', f'object_category{i}.npy'), allow_pickle=True)))
    frames.sort(key=lambda f: f['timestamp'])
    return frames


def load_rig(realdata: str | None = None) -> dict:
    """``{camera: (cam2img (3, 3) at 1600x900, cam2ego (4, 4))}`` of the nuScenes demo sample."""
    with open(os.path.join(realdata or default_realdata(), RIG_INFO), 'rb') as f:
        info = pickle.load(f)['data_list'][0]
    return {c: (np.asarray(info['images'][c]['cam2img'], np.float64)[:3, :3],
                np.asarray(info['images'][c]['cam2ego'], np.float64)) for c in CAMERAS}


def box_local(points: np.ndarray, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(inside (N,) bool, local (N, 3))``: points in the box frame (origin at the bottom centre)."""
    x, y, z, w, length, h, yaw = box
    d = points - np.array([x, y, z])
    c, s = np.cos(yaw), np.sin(yaw)
    u = c * d[:, 0] + s * d[:, 1]
    v = -s * d[:, 0] + c * d[:, 1]
    inside = (np.abs(u) <= w / 2) & (np.abs(v) <= length / 2) & (d[:, 2] >= 0) & (d[:, 2] <= h)
    return inside, np.stack([u, v, d[:, 2]], -1)


def box_tracks(keyframes: list) -> dict:
    """``{instance token: [(keyframe, box index, global centre (3,), global yaw), ...]}`` of the annotated boxes
    (the box's bottom centre and the heading of its own x axis in the global frame)."""
    out = {}
    for k, f in enumerate(keyframes):
        l2g = f['ego2global'] @ f['lidar2ego']
        for j, (b, tok) in enumerate(zip(f['boxes'], f['box_tokens'])):
            head = l2g[:3, :3] @ np.array([np.cos(b[6]), np.sin(b[6]), 0.0])
            out.setdefault(str(tok), []).append((k, j, _tf(l2g, b[None, :3])[0], float(np.arctan2(head[1], head[0]))))
    return out


def pin_parked_boxes(keyframes: list, max_disp: float = PARKED_MAX_DISP, max_step: float = PARKED_MAX_STEP
                     ) -> tuple[list, list]:
    """The keyframes with every *parked* box at its mean global pose: ``(keyframes, parked tokens)``.

    A box whose horizontal centre moves less than ``max_disp`` metres from its first to its last keyframe and
    less than ``max_step`` between consecutive ones is taken to be a parked object whose annotation jitters
    (``benchmarks/bench_real_dynamic.py`` prints how far the boxes of the real keyframes move); the others
    (creeping and moving road users) keep their boxes. Box ``z`` and yaw are set in
    each keyframe's LiDAR frame from the mean global centre and the circular mean of the global yaws. Used by
    the diagnostic variant of the real-geometry case (``build_lidar_case(parked_mean_pose=True)``), in which
    each object's points are gathered with its annotated boxes (so a pedestrian shifting on the spot keeps
    them) and placed, in the GT and the rendered input alike, at the pinned ones: each parked object at one
    place, as real cameras would see it."""
    frames = [dict(f, boxes=np.array(f['boxes'], np.float64, copy=True)) for f in keyframes]
    parked = []
    for tok, obs in box_tracks(frames).items():
        cen = np.array([o[2] for o in obs])
        steps = np.linalg.norm(np.diff(cen[:, :2], axis=0), axis=1)
        if len(obs) < 2 or np.linalg.norm(cen[-1, :2] - cen[0, :2]) >= max_disp or steps.max() >= max_step:
            continue
        mean = cen.mean(axis=0)
        yaw = np.arctan2(np.mean([np.sin(o[3]) for o in obs]), np.mean([np.cos(o[3]) for o in obs]))
        for k, j, _, _ in obs:
            g2l = np.linalg.inv(frames[k]['ego2global'] @ frames[k]['lidar2ego'])
            head = g2l[:3, :3] @ np.array([np.cos(yaw), np.sin(yaw), 0.0])
            frames[k]['boxes'][j, :3] = _tf(g2l, mean[None])[0]
            frames[k]['boxes'][j, 6] = np.arctan2(head[1], head[0])
        parked.append(tok)
    return frames, parked


def box_to_frame(local: np.ndarray, box: np.ndarray) -> np.ndarray:
    x, y, z, _, _, _, yaw = box
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * local[:, 0] - s * local[:, 1] + x, s * local[:, 0] + c * local[:, 1] + y,
                     local[:, 2] + z], -1)


def _ground_cells(f, z_offset: float, cell: float = 1.0, reach: float = 20.0) -> dict:
    """``{(i, j): median global z}`` of the frame's driveable-surface points within ``reach``."""
    sel = (f['labels'] == CLASS_TO_ID['driveable_surface']) & (np.linalg.norm(f['points'][:, :2], axis=1) < reach)
    g = _tf(f['ego2global'] @ f['lidar2ego'], f['points'][sel])
    out = {}
    if not len(g):
        return out
    key = np.floor(g[:, :2] / cell).astype(np.int64)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, z = key[order], g[order, 2] + z_offset
    cut = np.flatnonzero(np.any(np.diff(key, axis=0) != 0, axis=1)) + 1
    for k, zs in zip(np.split(key, cut), np.split(z, cut)):
        out[(int(k[0, 0]), int(k[0, 1]))] = float(np.median(zs))
    return out


def ego_heights(frames: list) -> np.ndarray:
    """``(F,)`` ego heights (m, relative to the first keyframe) to add to the ego poses.

    nuScenes ego poses carry ``z = 0`` while their rotation holds the car's pitch and roll, so on
    a slope the keyframes' grounds do not meet (here about 0.2 m per keyframe). The height is
    integrated from the pitch along the horizontal motion (``dz = d_xy . forward_xy * tan
    pitch``), then each step is corrected by the median height difference of the driveable
    surface seen by both keyframes (1 m cells within 20 m)."""
    z = np.zeros(len(frames))
    for j in range(1, len(frames)):
        a, b = frames[j - 1]['ego2global'], frames[j]['ego2global']
        fwd = (a[:3, 0] + b[:3, 0]) / 2
        h = np.linalg.norm(fwd[:2])
        step = float((b[:2, 3] - a[:2, 3]) @ (fwd[:2] / h) * fwd[2] / h) if h > 0 else 0.0
        z[j] = z[j - 1] + step
        ca, cb = _ground_cells(frames[j - 1], z[j - 1]), _ground_cells(frames[j], z[j])
        common = set(ca) & set(cb)
        if len(common) >= 20:
            z[j] -= float(np.median([cb[c] - ca[c] for c in common]))
    return z


class Accumulation:
    """The LiDAR accumulation of a keyframe sequence (see the module docstring).

    ``placement``: keyframes (same order and poses) whose boxes place the objects in :meth:`frame_points`; the
    objects' points are gathered with the boxes of ``frames`` (default: those same boxes).
    """

    def __init__(self, frames: list, placement: list | None = None) -> None:
        self.frames = frames if placement is None else placement
        static_p, static_l, self.own = [], [], []
        self.objects = {}  # instance token -> list of (local points, labels)
        dyn = np.isin(np.arange(256), DYNAMIC_IDS)
        for f in frames:
            keep = f['labels'] != 0
            p, lab = f['points'][keep], f['labels'][keep]
            is_dyn = dyn[lab]
            boxed = np.zeros(len(p), bool)
            for b, tok in zip(f['boxes'], f['box_tokens']):
                inside, loc = box_local(p, b)
                inside &= is_dyn & ~boxed
                if inside.any():
                    self.objects.setdefault(str(tok), []).append((loc[inside], lab[inside]))
                    boxed |= inside
            l2g = f['ego2global'] @ f['lidar2ego']
            static_p.append(_tf(l2g, p[~is_dyn]))
            static_l.append(lab[~is_dyn])
            loose = is_dyn & ~boxed
            self.own.append((_tf(l2g, p[loose]), lab[loose]))
        self.static_points = np.concatenate(static_p)
        self.static_labels = np.concatenate(static_l)

    def frame_points(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(points (N, 3) global, labels (N,) uint8)`` of the scene at keyframe ``k``."""
        f = self.frames[k]
        l2g = f['ego2global'] @ f['lidar2ego']
        pts, labs = [self.static_points, self.own[k][0]], [self.static_labels, self.own[k][1]]
        for b, tok in zip(f['boxes'], f['box_tokens']):
            parts = self.objects.get(str(tok))
            if parts:
                loc = np.concatenate([q for q, _ in parts])
                pts.append(_tf(l2g, box_to_frame(loc, b)))
                labs.append(np.concatenate([lab for _, lab in parts]))
        return np.concatenate(pts), np.concatenate(labs).astype(np.uint8)


def noisy_maps(depth: np.ndarray, sem: np.ndarray, fm: FMConfig,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(depth, conf, sem)`` of the simulated foundation model on a LiDAR render: the model runs on
    the gap-closed map (so that ring gaps are not depth jumps to the sky), then the pixels the
    render left empty are empty again (depth 0, label 255), as in the clean map."""
    from shelfocc.synthetic.fm import simulate_fm
    d_in, s_in = close_gaps(depth, sem)
    d, conf, s = simulate_fm(d_in, s_in, fm, rng)
    holes = (depth <= 0) & (d_in > 0)
    d[holes], conf[holes], s[holes] = 0.0, 0.0, IGNORE
    return d, conf, s


def voxel_labels(points_ego: np.ndarray, labels: np.ndarray, grid: VoxelGrid = OCC3D_GRID) -> np.ndarray:
    """``grid.shape uint8`` majority label of the points in each voxel (ties: lower id), 17 elsewhere."""
    idx, inside = grid.points_to_indices(points_ego)
    idx, lab = idx[inside], labels[inside].astype(np.int64)
    nx, ny, nz = grid.shape
    flat = (idx[:, 0] * ny + idx[:, 1]) * nz + idx[:, 2]
    counts = np.zeros((nx * ny * nz, FREE), np.int32)
    np.add.at(counts, (flat, lab), 1)
    sem = np.full(nx * ny * nz, FREE, np.uint8)
    occ = counts.sum(1) > 0
    sem[occ] = counts[occ].argmax(1)
    return sem.reshape(grid.shape)


def _params(map_hw, splat_radius, profiles):
    return dict(case_version=CASE_VERSION, map_hw=list(map_hw), splat_radius=splat_radius,
                profiles={k: _fm_json(v) for k, v in sorted(profiles.items())})


def _fm_json(fm):
    from shelfocc.synthetic.config import fm_asdict
    return json.loads(json.dumps(fm_asdict(fm), default=list))


def case_hash(map_hw: tuple = (225, 400), splat_radius: float = SPLAT_RADIUS, profiles: dict | None = None) -> str:
    return hashlib.sha1(json.dumps(_params(map_hw, splat_radius, profiles or {}), sort_keys=True)
                        .encode()).hexdigest()[:10]


def build_lidar_case(out_dir: str, realdata: str | None = None, map_hw: tuple = (225, 400),
                     splat_radius: float = SPLAT_RADIUS, profiles: dict | None = None, seed: int = 0,
                     frames: int | None = None, parked_mean_pose: bool = False) -> dict:
    """Write (or reuse) the real-geometry root; returns ``dict(root, info_file, gt_root, maps)``,
    ``maps[name] = (depth_root, semantic_root)`` for ``'gt'`` and each profile.

    Args:
        profiles: ``{name: FMConfig}`` noisy map sets to write (through the simulated FM).
        frames: use only the first ``frames`` keyframes (tests); default all.
        parked_mean_pose: the diagnostic variant: every parked object at its mean pose (:func:`pin_parked_boxes`).
    """
    from shelfocc.core import raycast

    profiles = dict(profiles or {})
    realdata = realdata or default_realdata()
    if not available(realdata):
        raise FileNotFoundError(f'{realdata}: the SurroundOcc keyframes or the nuScenes camera rig are missing')
    params = _params(map_hw, splat_radius, profiles)
    params.update(seed=seed, frames=frames)
    if parked_mean_pose:  # only then: the default root keeps its parameters
        params['parked_mean_pose'] = dict(placed_only=True, max_disp=PARKED_MAX_DISP, max_step=PARKED_MAX_STEP)
    maps = {'gt': (os.path.join(out_dir, 'depth', 'gt'), os.path.join(out_dir, 'semantics', 'gt'))}
    for name in profiles:
        maps[name] = (os.path.join(out_dir, 'depth', name), os.path.join(out_dir, 'semantics', name))
    out = dict(root=out_dir, info_file=os.path.join(out_dir, INFO_FILE), gt_root=os.path.join(out_dir, 'gts'),
               maps=maps)
    meta_path = os.path.join(out_dir, 'meta.json')
    if os.path.isfile(meta_path):
        with open(meta_path) as f:
            meta = json.load(f)
        if meta.get('params') == json.loads(json.dumps(params)) and meta.get('complete'):
            return out
    keyframes = load_keyframes(realdata)
    if frames:
        keyframes = keyframes[:frames]
    heights = ego_heights(keyframes)
    for f, dz in zip(keyframes, heights):
        f['ego2global'] = f['ego2global'].copy()
        f['ego2global'][2, 3] += dz
    rig = load_rig(realdata)
    placement = None
    if parked_mean_pose:  # the objects' points gathered with their annotated boxes, placed at the pinned ones
        placement, parked = pin_parked_boxes(keyframes)
        logger.info('real-geometry case: %d parked objects at their mean pose', len(parked))
    acc = Accumulation(keyframes, placement)
    grid = OCC3D_GRID
    mh, mw = map_hw
    infos, stats = [], dict(points_static=int(len(acc.static_points)), objects=len(acc.objects))
    for k, f in enumerate(keyframes):
        pts, labs = acc.frame_points(k)
        e2g = f['ego2global']
        g2e = np.linalg.inv(e2g)
        images, cam2grid, ks, hws = {}, [], [], []
        for ci, cam in enumerate(CAMERAS):
            k_img, c2e = rig[cam]
            rel = f'samples/{cam}/{SCENE}__{cam}__{f["timestamp"]}.jpg'
            images[cam] = dict(img_path=rel, cam2img=k_img.tolist(), cam2ego=c2e.tolist(), ego2global=e2g.tolist(),
                               height=IMAGE_HW[0], width=IMAGE_HW[1], timestamp=f['timestamp'])
            k_map = scale_intrinsics(k_img, mw / IMAGE_HW[1], mh / IMAGE_HW[0])
            c2g = e2g @ c2e
            depth, sem = render_points(_tf(np.linalg.inv(c2g), pts), labs, k_map, map_hw, splat_radius,
                                       up=np.linalg.inv(c2g)[:3, :3] @ np.array([0.0, 0.0, 1.0]))
            stem = os.path.splitext(rel)[0]
            sio.save_depth(os.path.join(maps['gt'][0], stem + '.npz'), depth)
            sio.save_semantics(os.path.join(maps['gt'][1], stem + '.png'), sem)
            for pi, (name, fm) in enumerate(profiles.items()):
                rng = np.random.default_rng([seed, 1000 + pi, k, ci, 7])
                d_sim, conf, s_sim = noisy_maps(depth, sem, fm, rng)
                sio.save_depth(os.path.join(maps[name][0], stem + '.npz'), d_sim, conf)
                sio.save_semantics(os.path.join(maps[name][1], stem + '.png'), s_sim)
            cam2grid.append(c2e)
            ks.append(k_img)
            hws.append(IMAGE_HW)
        gt = voxel_labels(_tf(g2e, pts), labs, grid)
        occupied = gt != FREE
        mask_camera = raycast.camera_visibility(occupied, grid, np.stack(cam2grid), np.stack(ks), np.array(hws))
        scan = _tf(f['lidar2ego'], f['points'][f['labels'] != 0])
        origin = f['lidar2ego'][:3, 3][None]
        passes, hits = raycast.count_ray_traversals(origin, np.zeros(len(scan), np.int32), scan.astype(np.float32),
                                                    grid)
        token = f['token']
        sio.save_labels(os.path.join(out_dir, 'gts', SCENE, token, 'labels.npz'), gt, mask_camera.astype(np.uint8),
                        ((passes > 0) | (hits > 0)).astype(np.uint8))
        infos.append(dict(token=token, sample_idx=k, scene_name=SCENE, frame_idx=k, timestamp=f['timestamp'],
                          ego2global=e2g.tolist(), images=images,
                          lidar_points=dict(lidar2ego=f['lidar2ego'].tolist()),
                          occ_path=f'gts/{SCENE}/{token}', prev='', next=''))
    for a, b in zip(infos[:-1], infos[1:]):
        a['next'], b['prev'] = b['token'], a['token']
    sio.write_pickle(out['info_file'], dict(metainfo=dict(dataset='shelfocc-lidar-case', source=SURROUNDOCC_DIR),
                                            data_list=infos))
    sio.write_json(meta_path, dict(dataset='shelfocc-lidar-case', params=params, stats=stats,
                                   frames=len(infos), complete=True))
    return out
