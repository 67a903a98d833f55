"""Scene-by-scene label runs: resumable, atomic, with per-scene status and provenance.

Output layout under ``out_dir``::

    gts/<scene_name>/<token>/labels.npz   Occ3D labels of each keyframe
    status/<scene_name>.json              running | finished | failed (+ traceback), config hash, stats
    shelfocc_infos.pkl                    the input infos of finished scenes, occ_path -> gts/...
    meta.json                             full config, input roots, package version, scenes
"""
from __future__ import annotations

import datetime
import hashlib
import json
import logging
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed

from shelfocc.fileio import InputError, save_labels, write_json, write_pickle
from shelfocc.version import __version__
from shelfocc.labelgen.config import EngineConfig
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.fileio.infos import group_scenes, load_infos

logger = logging.getLogger(__name__)

OUT_INFOS = 'shelfocc_infos.pkl'


def config_hash(cfg: EngineConfig) -> str:
    return hashlib.sha1(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:12]


def label_path(out_dir: str, scene: str, token: str) -> str:
    return os.path.join(out_dir, 'gts', scene, token, 'labels.npz')


def _status_path(out_dir: str, scene: str) -> str:
    return os.path.join(out_dir, 'status', f'{scene}.json')


def read_status(out_dir: str, scene: str):
    p = _status_path(out_dir, scene)
    if not os.path.isfile(p):
        return None
    try:
        with open(p) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def scene_complete(out_dir: str, scene: str, frames, chash: str) -> bool:
    st = read_status(out_dir, scene)
    return (st is not None and st.get('state') == 'finished' and st.get('config_hash') == chash
            and all(os.path.isfile(label_path(out_dir, scene, f.token)) for f in frames))


def _process_scene(cfg, depth_root, semantic_root, out_dir, scene, frames, chash, threads=None):
    """Label one scene; returns its status dict (never raises for data errors)."""
    if threads:
        import numba
        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    t0 = time.perf_counter()
    status = {'scene': scene, 'state': 'running', 'config_hash': chash, 'frames': len(frames),
              'started': datetime.datetime.now().isoformat(timespec='seconds')}
    write_json(_status_path(out_dir, scene), status)
    try:
        engine = SceneLabeler(cfg, depth_root, semantic_root)
        per_frame = {}
        for frame, labels, stats in engine.label_scene(frames):
            save_labels(label_path(out_dir, scene, frame.token), **labels)
            per_frame[frame.token] = stats
        status.update(state='finished', seconds=round(time.perf_counter() - t0, 2), frame_stats=per_frame)
    except (InputError, ValueError, OSError) as e:
        status.update(state='failed', error=str(e), traceback=traceback.format_exc())
    write_json(_status_path(out_dir, scene), status)
    return status


def run_labels(data_root: str, info_file: str, depth_root: str, semantic_root: str, out_dir: str,
               cfg: EngineConfig, scenes=None, workers: int = 1, overwrite: bool = False,
               progress: bool = True) -> dict:
    """Generate labels for the scenes of an info file.

    Finished scenes with the same configuration are skipped unless ``overwrite``; a different
    configuration in an existing ``out_dir`` is refused (use another ``out_dir`` or ``overwrite``).
    A scene that fails is recorded as failed with its error and the run goes on.

    Returns a summary ``{'finished': [...], 'skipped': [...], 'failed': {scene: error}}``.
    """
    cfg.validate()
    chash = config_hash(cfg)
    metainfo, infos = load_infos(info_file)
    grouped = group_scenes(infos, data_root, cfg.inputs.img_prefix, where=info_file, scenes=scenes)
    if not grouped:
        raise InputError(f'{info_file}: no frames to process')
    os.makedirs(out_dir, exist_ok=True)
    meta_path = os.path.join(out_dir, 'meta.json')
    if os.path.isfile(meta_path) and not overwrite:
        with open(meta_path) as f:
            old = json.load(f)
        if old.get('config_hash') != chash:
            raise InputError(f'{out_dir} holds labels of another configuration (hash {old.get("config_hash")} '
                             f'!= {chash}); pass --overwrite or choose another --out-dir')
    logger.info('ShelfOcc %s label engine, config %s:\n%s', __version__, chash,
                json.dumps(cfg.to_dict(), indent=1, sort_keys=True))
    todo, summary = [], {'finished': [], 'skipped': [], 'failed': {}}
    for scene, frames in grouped.items():
        if not overwrite and scene_complete(out_dir, scene, frames, chash):
            summary['skipped'].append(scene)
        else:
            todo.append((scene, frames))
    logger.info('%d scenes: %d to do, %d already complete', len(grouped), len(todo), len(summary['skipped']))
    bar = _bar(len(todo), progress)
    args = (cfg, depth_root, semantic_root, out_dir)
    if workers <= 1 or len(todo) <= 1:
        results = []
        for scene, frames in todo:
            results.append(_process_scene(*args, scene, frames, chash))
            bar.update(1)
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        results = []
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = [ex.submit(_process_scene, *args, s, fr, chash, threads) for s, fr in todo]
            for fut in as_completed(futs):
                results.append(fut.result())
                bar.update(1)
    bar.close()
    for st in results:
        if st['state'] == 'finished':
            summary['finished'].append(st['scene'])
        else:
            summary['failed'][st['scene']] = st.get('error', '?')
            logger.error('scene %s failed: %s', st['scene'], st.get('error'))
    _write_outputs(out_dir, info_file, metainfo, infos, cfg, chash, data_root, depth_root, semantic_root)
    return summary


def _bar(total, enabled):
    from tqdm import tqdm
    return tqdm(total=total, desc='scenes', unit='scene', disable=not enabled)


def _write_outputs(out_dir, info_file, metainfo, infos, cfg, chash, data_root, depth_root, semantic_root):
    """Training infos and meta.json for every finished scene of the input infos."""
    finished_scenes, data_list = [], []
    names = []
    for info in infos:
        n = info.get('scene_name')
        if n not in names:
            names.append(n)
    done = {}
    for n in names:
        st = read_status(out_dir, n)
        done[n] = st is not None and st.get('state') == 'finished' and st.get('config_hash') == chash
        if done[n]:
            finished_scenes.append(n)
    for info in infos:
        if done.get(info.get('scene_name')):
            new = dict(info)
            new['occ_path'] = os.path.join('gts', info['scene_name'], str(info['token']))
            data_list.append(new)
    meta = dict(metainfo)
    meta['shelfocc'] = {'version': __version__, 'config_hash': chash, 'labels_root': 'gts'}
    write_pickle(os.path.join(out_dir, OUT_INFOS), {'metainfo': meta, 'data_list': data_list})
    write_json(os.path.join(out_dir, 'meta.json'), {
        'generator': 'shelfocc', 'version': __version__, 'format': 'occ3d-nuscenes',
        'config_hash': chash, 'config': cfg.to_dict(),
        'inputs': {'data_root': os.path.abspath(data_root), 'info_file': os.path.abspath(info_file),
                   'depth_root': os.path.abspath(depth_root), 'semantic_root': os.path.abspath(semantic_root)},
        'scenes_finished': finished_scenes,
        'written': datetime.datetime.now().isoformat(timespec='seconds')})
