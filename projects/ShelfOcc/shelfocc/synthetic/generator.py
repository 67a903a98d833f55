"""Write a synthetic nuScenes-like data root (images, infos, depth/semantic caches, Occ3D GT).

Layout under ``out_dir``::

    samples/CAM_*/<scene>__<CAM>__<timestamp>.jpg     rendered RGB (image_hw)
    infos/shelfocc_synthetic_infos{,_train,_val}.pkl  mmdet3d v2 style infos (all / split)
    depth/gt/samples/CAM_*/<stem>.npz                 perfect z-depth (map_hw), 0 = sky
    semantics/gt/samples/CAM_*/<stem>.png             perfect semantics, 255 = sky
    semantics/gt/samples/CAM_*/<stem>.inst.png        perfect instance ids (uint16, one per solid, 0 = none)
    depth/sim/..., semantics/sim/...                  simulated foundation model (simulate_fm)
    gts/<scene>/<token>/labels.npz                    Occ3D GT in the keyframe's ego frame
    meta.json                                         config, seed, versions, timings (written last)

Splits: frame ``i`` of a scene is val when ``i % val_every == val_every - 1``, else train.
Rendering happens at ``map_hw``; images are bilinearly upsampled to ``image_hw`` (their intrinsics
scale with :func:`shelfocc.core.geometry.scale_intrinsics`). Every file is written atomically and
skipped when present (unless ``overwrite``), so an interrupted run resumes; output is a
deterministic function of the config (seed included).
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time

import cv2
import numpy as np
from tqdm import tqdm

from shelfocc import fileio as sio
from shelfocc.core.classes import OCC3D_CLASSES
from shelfocc.core.geometry import cam2grid, scale_intrinsics
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.fileio.infos import load_infos
from shelfocc.fileio.paths import (
    DEPTH_EXT,
    INSTANCE_EXT,
    LABELS_SUBDIR,
    SEMANTIC_EXT,
    cache_path,
    label_path,
    occ_rel_path,
)
from shelfocc.synthetic.cameras import LIDAR2EGO, cam2ego, cam2img, get_cameras
from shelfocc.synthetic.config import FMConfig, SyntheticConfig
from shelfocc.synthetic.fm import corrupt_instances, simulate_fm
from shelfocc.synthetic.labels import frame_labels
from shelfocc.synthetic.scene import SyntheticScene
from shelfocc.synthetic.views import SceneSnapshot
from shelfocc.version import __version__

logger = logging.getLogger(__name__)

GENERATOR_VERSION = '1.0'
INFO_STEM = 'shelfocc_synthetic_infos'
BASE_TIMESTAMP_US = 1_533_000_000_000_000


def scene_name(index: int) -> str:
    return f'synth-{index:04d}'


def frame_token(seed: int, scene: str, frame: int) -> str:
    """Deterministic 32-hex sample token."""
    return hashlib.md5(f'shelfocc-synthetic/{seed}/{scene}/{frame}'.encode()).hexdigest()


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=sio.files._json_default))


def _mat(m) -> list:
    return np.asarray(m, dtype=np.float64).tolist()


class _Timer(dict):
    """Wall seconds per stage; ``cpu`` holds the process CPU seconds (all threads) per stage."""

    def __init__(self):
        super().__init__()
        self.cpu = {}
        self._c0 = time.process_time()

    def add(self, key, t0):
        self[key] = self.get(key, 0.0) + time.perf_counter() - t0
        c = time.process_time()
        self.cpu[key] = self.cpu.get(key, 0.0) + c - self._c0
        self._c0 = c

    def mark(self):
        """Start CPU accounting for the next stage."""
        self._c0 = time.process_time()


def build_frame_info(cfg: SyntheticConfig, scene: SyntheticScene, scene_idx: int, frame: int,
                     sample_idx: int) -> dict:
    """The info dict of one keyframe (see the module docstring of :mod:`shelfocc.synthetic`)."""
    name = scene_name(scene_idx)
    t = frame * cfg.frame_interval_us * 1e-6
    ts = BASE_TIMESTAMP_US + scene_idx * 1_000_000_000 + frame * cfg.frame_interval_us
    ego2global = scene.ego_pose(t)
    token = frame_token(cfg.seed, name, frame)
    images = {}
    for spec in get_cameras(cfg.cameras):
        cts = ts + spec.time_offset_us
        c2e = cam2ego(spec)
        e2g_cam = scene.ego_pose(t + spec.time_offset_us * 1e-6)
        lidar2cam = np.linalg.inv(c2e) @ np.linalg.inv(e2g_cam) @ ego2global @ LIDAR2EGO
        images[spec.name] = dict(
            img_path=f'samples/{spec.name}/{name}__{spec.name}__{cts}.jpg',
            cam2img=_mat(cam2img(spec, cfg.image_hw)), cam2ego=_mat(c2e), ego2global=_mat(e2g_cam),
            lidar2cam=_mat(lidar2cam), height=cfg.image_hw[0], width=cfg.image_hw[1], timestamp=int(cts),
            sample_data_token=frame_token(cfg.seed, name, f'{frame}/{spec.name}'))
    return dict(token=token, sample_idx=sample_idx, scene_name=name, frame_idx=frame, timestamp=int(ts),
                ego2global=_mat(ego2global), images=images, lidar_points=dict(lidar2ego=_mat(LIDAR2EGO)),
                occ_path=occ_rel_path(name, token), prev='', next='', instances=[])


def _write_view(out_dir, cfg, rel_img, snapshot, ci, scene_idx, frame, cam_idx, overwrite, timer):
    """Render and write one camera's image, depth/semantic caches (gt and sim) if missing."""
    paths = dict(img=os.path.join(out_dir, rel_img),
                 depth=cache_path(os.path.join(out_dir, 'depth', 'gt'), rel_img, DEPTH_EXT),
                 sem=cache_path(os.path.join(out_dir, 'semantics', 'gt'), rel_img, SEMANTIC_EXT),
                 inst=cache_path(os.path.join(out_dir, 'semantics', 'gt'), rel_img, INSTANCE_EXT))
    if cfg.simulate_fm:
        paths['depth_sim'] = cache_path(os.path.join(out_dir, 'depth', 'sim'), rel_img, DEPTH_EXT)
        paths['sem_sim'] = cache_path(os.path.join(out_dir, 'semantics', 'sim'), rel_img, SEMANTIC_EXT)
        paths['inst_sim'] = cache_path(os.path.join(out_dir, 'semantics', 'sim'), rel_img, INSTANCE_EXT)
    if not overwrite and all(os.path.isfile(p) for p in paths.values()):
        return 0
    t0 = time.perf_counter()
    timer.mark()
    k_img = np.asarray(ci['cam2img'])
    mh, mw = cfg.map_hw
    k_map = scale_intrinsics(k_img, mw / ci['width'], mh / ci['height'])
    cam2global = np.asarray(ci['ego2global']) @ np.asarray(ci['cam2ego'])
    depth, sem, rgb, inst = snapshot.render(cam2global, k_map, cfg.map_hw, cfg.max_depth, instances=True)
    timer.add('render', t0)
    t0 = time.perf_counter()
    if (mh, mw) != tuple(cfg.image_hw):
        rgb = cv2.resize(rgb, (cfg.image_hw[1], cfg.image_hw[0]), interpolation=cv2.INTER_LINEAR)
    ok, buf = cv2.imencode('.jpg', rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(cfg.jpeg_quality)])
    if not ok:
        raise OSError(f'{paths["img"]}: JPEG encoding failed')
    sio.write_bytes(paths['img'], buf.tobytes())
    sio.save_depth(paths['depth'], depth)
    sio.save_instances(paths['inst'], inst)
    sio.save_semantics(paths['sem'], sem)
    timer.add('write', t0)
    if cfg.simulate_fm:
        t0 = time.perf_counter()
        timer.mark()
        rng = np.random.default_rng([cfg.seed, scene_idx, frame, cam_idx, 7])
        d_sim, conf, s_sim = simulate_fm(depth, sem, cfg.fm, rng)
        sio.save_depth(paths['depth_sim'], d_sim, conf)
        sio.save_instances(paths['inst_sim'], corrupt_instances(inst, s_sim, cfg.fm, _instance_rng(
            cfg.seed, scene_idx, frame, cam_idx)))
        sio.save_semantics(paths['sem_sim'], s_sim)
        timer.add('fm', t0)
    return 1


def _check_existing(meta_path: str, cfg_json: dict, overwrite: bool):
    """True when a complete root with the same config exists; raises on a different config."""
    if overwrite or not os.path.isfile(meta_path):
        return False
    try:
        with open(meta_path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as e:
        raise sio.InputError(f'{meta_path}: unreadable ({e}); pass overwrite=True to regenerate') from None
    if meta.get('config') != cfg_json:
        diff = sorted(k for k in cfg_json if meta.get('config', {}).get(k) != cfg_json[k])
        raise sio.InputError(f'{meta_path}: the existing root was generated with a different config '
                             f'(keys {diff}); pass overwrite=True (--overwrite) or use another out_dir')
    return bool(meta.get('complete'))


def generate(cfg: SyntheticConfig, out_dir: str, overwrite: bool = False, progress: bool = True) -> dict:
    """Generate (or complete) a synthetic data root.

    Args:
        cfg: the config (seed included).
        out_dir: data root to write.
        overwrite: rewrite every file (and first delete ``gts/<scene>`` of the scenes generated,
            so no stale frames of an earlier config remain there); otherwise existing files are
            kept and a complete root with the same config is skipped entirely.
        progress: show a tqdm bar.

    Returns:
        summary dict: ``out_dir``, ``frames``, ``views_rendered``, ``skipped``, ``seconds`` (wall),
        ``cpu_seconds`` (process CPU, all threads) and per-stage ``timings`` / ``cpu_timings`` (s).
    """
    t_start = time.perf_counter()
    c_start = time.process_time()
    cfg_json = _jsonable(cfg.to_dict())
    meta_path = os.path.join(out_dir, 'meta.json')
    n_frames = cfg.num_scenes * cfg.num_frames
    if _check_existing(meta_path, cfg_json, overwrite):
        logger.info('%s is complete with this config; nothing to do', out_dir)
        return dict(out_dir=out_dir, frames=n_frames, views_rendered=0, skipped=True,
                    seconds=time.perf_counter() - t_start, cpu_seconds=time.process_time() - c_start,
                    timings={}, cpu_timings={})
    timer = _Timer()
    infos, rendered = [], 0
    if overwrite:  # GT folders are scanned by evaluators: drop stale frames of a previous config
        for si in range(cfg.num_scenes):
            shutil.rmtree(os.path.join(out_dir, LABELS_SUBDIR, scene_name(si)), ignore_errors=True)
    # an incomplete marker first: a resumed run with another config is refused by _check_existing
    sio.write_json(meta_path, dict(dataset='shelfocc-synthetic', generator_version=GENERATOR_VERSION,
                                   seed=cfg.seed, config=cfg_json, complete=False))
    bar = tqdm(total=n_frames, desc='synthetic frames', disable=not progress)
    for si in range(cfg.num_scenes):
        t0 = time.perf_counter()
        timer.mark()
        scene = SyntheticScene(cfg.scene_config(si), si)
        timer.add('layout', t0)
        scene_infos = []
        for fi in range(cfg.num_frames):
            info = build_frame_info(cfg, scene, si, fi, sample_idx=len(infos) + len(scene_infos))
            t_frame = fi * cfg.frame_interval_us * 1e-6
            specs = get_cameras(cfg.cameras)
            for ci_idx, spec in enumerate(specs):
                ci = info['images'][spec.name]
                t0 = time.perf_counter()
                timer.mark()
                snap = SceneSnapshot(scene, t_frame + spec.time_offset_us * 1e-6)
                timer.add('render', t0)
                rendered += _write_view(out_dir, cfg, ci['img_path'], snap, ci, si, fi, ci_idx, overwrite, timer)
            gt_path = label_path(os.path.join(out_dir, LABELS_SUBDIR), info['scene_name'], info['token'])
            if overwrite or not os.path.isfile(gt_path):
                t0 = time.perf_counter()
                timer.mark()
                labels = keyframe_labels(cfg, scene, info, fi, OCC3D_GRID)
                timer.add('labels', t0)
                t0 = time.perf_counter()
                timer.mark()
                sio.save_labels(gt_path, labels['semantics'], labels['mask_camera'], labels['mask_lidar'])
                timer.add('write', t0)
            scene_infos.append(info)
            bar.update(1)
        for a, b in zip(scene_infos[:-1], scene_infos[1:]):
            a['next'], b['prev'] = b['token'], a['token']
        infos.extend(scene_infos)
    bar.close()
    _write_infos(out_dir, cfg, infos)
    seconds = time.perf_counter() - t_start
    cpu_seconds = time.process_time() - c_start
    timings = {k: round(v, 3) for k, v in timer.items()}
    cpu_timings = {k: round(v, 3) for k, v in timer.cpu.items()}
    sio.write_json(meta_path, dict(
        dataset='shelfocc-synthetic', generator_version=GENERATOR_VERSION, shelfocc_version=__version__,
        seed=cfg.seed, config=cfg_json, frames=n_frames, scenes=[scene_name(i) for i in range(cfg.num_scenes)],
        grid=dict(pc_range=OCC3D_GRID.pc_range, voxel_size=OCC3D_GRID.voxel_size),
        splits=dict(rule=f'frame_idx % {cfg.val_every} == {cfg.val_every - 1} -> val'),
        last_run=dict(seconds=round(seconds, 2), cpu_seconds=round(cpu_seconds, 2), views_rendered=rendered,
                      timings=timings, cpu_timings=cpu_timings), complete=True))
    logger.info('wrote %d frames (%d views rendered) to %s in %.1f s', n_frames, rendered, out_dir, seconds)
    return dict(out_dir=out_dir, frames=n_frames, views_rendered=rendered, skipped=False, seconds=seconds,
                cpu_seconds=cpu_seconds, timings=timings, cpu_timings=cpu_timings)


def keyframe_labels(cfg: SyntheticConfig, scene: SyntheticScene, info: dict, frame: int,
                    grid: VoxelGrid = OCC3D_GRID) -> dict:
    """GT of keyframe ``frame`` of ``scene`` (its info ``info``) on ``grid`` in its ego frame
    (:func:`~shelfocc.synthetic.labels.frame_labels`; Occ3D-nuScenes class ids)."""
    snap = SceneSnapshot(scene, frame * cfg.frame_interval_us * 1e-6)
    e2g = np.asarray(info['ego2global'])
    cams = [info['images'][s.name] for s in get_cameras(cfg.cameras)]
    c2g = cam2grid(e2g, np.stack([c['ego2global'] for c in cams]), np.stack([c['cam2ego'] for c in cams]),
                   rigid=False)
    k = np.stack([np.asarray(c['cam2img']) for c in cams])
    hw = np.array([[c['height'], c['width']] for c in cams])
    return frame_labels(scene, snap, e2g, c2g, k, hw, grid, cfg)


def resimulate_fm(data_root: str, fm: FMConfig, depth_out: str, semantic_out: str, seed: int = 0,
                  overwrite: bool = False, progress: bool = False) -> int:
    """Write simulated foundation-model caches from a root's perfect caches, with other parameters.

    Reads ``depth/gt`` and ``semantics/gt`` of every image in the root's info file and writes
    ``<depth_out>/<rel>/<stem>.npz`` (with ``conf``) and ``<semantic_out>/<rel>/<stem>.png``; the
    per-image random streams are those of :func:`generate` for the same seed. Returns the number of
    images written.
    """
    infos = load_infos(os.path.join(data_root, 'infos', f'{INFO_STEM}.pkl'))[1]
    scene_ids = {}
    n = 0
    for info in tqdm(infos, desc='simulated FM', disable=not progress):
        si = scene_ids.setdefault(info['scene_name'], int(info['scene_name'].rsplit('-', 1)[-1]))
        for ci_idx, ci in enumerate(info['images'].values()):
            rel = ci['img_path']
            d_path = cache_path(depth_out, rel, DEPTH_EXT)
            s_path = cache_path(semantic_out, rel, SEMANTIC_EXT)
            if not overwrite and os.path.isfile(d_path) and os.path.isfile(s_path):
                continue
            where = f'scene {info["scene_name"]}, frame {info["token"]}'
            depth, _ = sio.load_depth(cache_path(os.path.join(data_root, 'depth', 'gt'), rel, DEPTH_EXT), where)
            sem = sio.load_semantics(cache_path(os.path.join(data_root, 'semantics', 'gt'), rel, SEMANTIC_EXT),
                                     where)
            rng = np.random.default_rng([seed, si, int(info['frame_idx']), ci_idx, 7])
            d_sim, conf, s_sim = simulate_fm(depth, sem, fm, rng)
            sio.save_depth(d_path, d_sim, conf)
            gt_inst = cache_path(os.path.join(data_root, 'semantics', 'gt'), rel, INSTANCE_EXT)
            if os.path.isfile(gt_inst):  # roots generated before instance maps existed have none
                inst = sio.load_instances(gt_inst, where, sem.shape)
                sio.save_instances(cache_path(semantic_out, rel, INSTANCE_EXT), corrupt_instances(
                    inst, s_sim, fm, _instance_rng(seed, si, int(info['frame_idx']), ci_idx)))
            sio.save_semantics(s_path, s_sim)
            n += 1
    return n


def _instance_rng(seed: int, scene_idx: int, frame: int, cam_idx: int) -> np.random.Generator:
    """The random stream of one image's simulated instance map (apart from the depth and class maps')."""
    return np.random.default_rng([seed, scene_idx, frame, cam_idx, 9])


def _write_infos(out_dir: str, cfg: SyntheticConfig, infos: list):
    def meta(split):
        return dict(dataset='shelfocc-synthetic', version=GENERATOR_VERSION, classes=OCC3D_CLASSES,
                    split=split, seed=cfg.seed, info_version='1.1')
    ve = max(int(cfg.val_every), 1)
    val = [i for i in infos if ve > 1 and i['frame_idx'] % ve == ve - 1]
    train = [i for i in infos if not (ve > 1 and i['frame_idx'] % ve == ve - 1)]
    folder = os.path.join(out_dir, 'infos')
    for split, items in (('all', infos), ('train', train), ('val', val)):
        suffix = '' if split == 'all' else f'_{split}'
        sio.write_pickle(os.path.join(folder, f'{INFO_STEM}{suffix}.pkl'),
                         dict(metainfo=meta(split), data_list=items))
