"""Writing the depth and semantic caches (resumable: finished files are skipped).

Every file is written atomically (``shelfocc.fileio``), so an interrupted run leaves only complete
files and the next run resumes where it stopped. A ``meta.json`` at the cache root records the
model settings and map resolution; a run with different settings into the same root is refused
unless ``overwrite`` is set (mixing models in one cache would be silent corruption).
"""
from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from shelfocc.fileio import InputError, load_json, save_depth, save_instances, save_semantics, write_json
from shelfocc.fileio.paths import DEPTH_EXT, INSTANCE_EXT, SEMANTIC_EXT, cache_path, check_file_entry
from shelfocc.foundation.base import DepthEstimator, ImageRecord, Segmenter
from shelfocc.foundation.records import map_hw, map_intrinsics, read_rgb
from shelfocc.version import __version__

logger = logging.getLogger(__name__)


@dataclass
class CacheConfig:
    """Where and at which resolution a cache is written.

    Attributes:
        data_root: root the images' ``img_path`` is relative to.
        out_root: cache root.
        map_size: ``(h, w)`` of every map; None: ``map_scale`` times the image size.
        map_scale: map size / image size when ``map_size`` is None (0.5: 1600x900 -> 800x450).
        overwrite: recompute existing files (and accept a different ``meta.json``).
        progress: show tqdm bars.
    """

    data_root: str
    out_root: str
    map_size: tuple | None = None
    map_scale: float = 0.5
    overwrite: bool = False
    progress: bool = True


def missing(records: Iterable[ImageRecord], root: str, ext: str) -> list:
    """Records whose cache file under ``root`` does not exist yet or is not whole
    (:func:`shelfocc.fileio.integrity.intact`: cut short, empty, random bytes; a damaged file is
    logged and done again)."""
    from shelfocc.fileio.integrity import intact
    out = []
    for r in records:
        path = cache_path(root, r.rel, ext)
        if not os.path.lexists(path):
            out.append(r)
            continue
        why = intact(path, members=('depth',) if ext == DEPTH_EXT else ())
        if why:
            logger.warning('%s: %s; not trusted, computed again', path, why)
            if not os.path.isfile(path) and os.path.islink(path):
                os.remove(path)            # a dangling link: the atomic write would follow it
            out.append(r)
    return out


def check_meta(cfg: CacheConfig, meta: dict) -> None:
    """Write ``<out_root>/meta.json``, or check that an existing one describes the same settings."""
    path = os.path.join(cfg.out_root, 'meta.json')
    meta = json.loads(json.dumps(dict(meta, map_size=cfg.map_size, map_scale=cfg.map_scale)))
    if os.path.lexists(path) and not cfg.overwrite:
        check_file_entry(path)
        old = load_json(path, 'cache meta.json')
        if not isinstance(old, dict):
            raise InputError(f'{path}: not a cache meta.json (a JSON {type(old).__name__}, not an object); '
                             'use another --out-root or --overwrite')
        old_settings = {k: v for k, v in old.items() if k not in ('shelfocc_version',)}
        if old_settings != meta:
            diff = sorted(k for k in set(old_settings) | set(meta) if old_settings.get(k) != meta.get(k))
            raise InputError(f'{path}: cache was written with other settings ({", ".join(diff)}); '
                             f'use another --out-root or --overwrite')
        return
    write_json(path, dict(meta, shelfocc_version=__version__))


def write_semantic_cache(records: Sequence[ImageRecord], segmenter: Segmenter, cfg: CacheConfig) -> dict:
    """Segment every image of ``records`` not yet cached (or whose file is not whole); returns
    ``{'done', 'skipped'}`` counts, and ``failed: {image path: message}`` when images could not be
    read (those are left out, the others done)."""
    from tqdm import tqdm
    check_meta(cfg, segmenter.describe())
    todo = list(records) if cfg.overwrite else missing(records, cfg.out_root, SEMANTIC_EXT)
    failed = {}
    for rec in tqdm(todo, desc='semantics', unit='img', disable=not cfg.progress):
        hw = map_hw(rec.height, rec.width, cfg.map_size, cfg.map_scale)
        try:
            image = read_rgb(cfg.data_root, rec)
        except InputError as e:
            failed[os.path.join(cfg.data_root, rec.rel)] = str(e)
            continue
        res = segmenter.segment(image, hw)
        if res.labels.shape != hw or res.labels.dtype != np.uint8:
            raise RuntimeError(f'{rec.rel}: segmenter returned {res.labels.shape} {res.labels.dtype}, '
                               f'expected {hw} uint8')
        if res.instances is not None:  # first: the class map marks the image done on resume
            if res.instances.shape != hw:
                raise RuntimeError(f'{rec.rel}: segmenter returned a {res.instances.shape} instance map, '
                                   f'expected {hw}')
            save_instances(cache_path(cfg.out_root, rec.rel, INSTANCE_EXT), res.instances)
        save_semantics(cache_path(cfg.out_root, rec.rel, SEMANTIC_EXT), res.labels)
    return dict(done=len(todo) - len(failed), skipped=len(records) - len(todo),
                **({'failed': failed} if failed else {}))


def depth_windows(records: Iterable[ImageRecord], window: int) -> list:
    """Consecutive windows of at most ``window`` records; a window never spans two scenes or sizes."""
    out, cur = [], []
    for r in records:
        if cur and (len(cur) == window or r.scene != cur[0].scene
                    or (r.height, r.width) != (cur[0].height, cur[0].width)):
            out.append(cur)
            cur = []
        cur.append(r)
    if cur:
        out.append(cur)
    return out


def write_depth_cache(records: Iterable[ImageRecord], estimator: DepthEstimator, cfg: CacheConfig) -> dict:
    """Run ``estimator`` on windows of views with missing (or not whole) depth files; returns counts
    (``failed: {image path: message}`` too when images could not be read: their windows are left
    out, the others done).

    A window is recomputed whole when any of its files is missing (multi-view models need the
    same neighbours to give the same answer); files that exist are rewritten only with
    ``overwrite``.
    """
    from tqdm import tqdm
    check_meta(cfg, estimator.describe())
    windows = depth_windows(records, max(1, int(estimator.window)))
    done = skipped = 0
    failed = {}
    for win in tqdm(windows, desc='depth', unit='window', disable=not cfg.progress):
        todo = win if cfg.overwrite else missing(win, cfg.out_root, DEPTH_EXT)
        if not todo:
            skipped += len(win)
            continue
        hw = map_hw(win[0].height, win[0].width, cfg.map_size, cfg.map_scale)
        try:
            images = [read_rgb(cfg.data_root, r) for r in win]
        except InputError as e:
            bad = next((r for r in win if os.path.join(cfg.data_root, r.rel) in str(e)), win[0])
            failed[os.path.join(cfg.data_root, bad.rel)] = str(e) + (
                f' ({len(todo)} depth maps of its window not written)' if len(win) > 1 else '')
            continue
        depth, conf = estimator.predict(images, np.stack([r.cam2img for r in win]),
                                        np.stack([r.cam2global for r in win]), hw)
        if depth.shape != (len(win),) + tuple(hw):
            raise RuntimeError(f'depth model returned {depth.shape}, expected {(len(win),) + tuple(hw)}')
        write = set(id(r) for r in todo)
        for i, r in enumerate(win):
            if id(r) in write:
                save_depth(cache_path(cfg.out_root, r.rel, DEPTH_EXT), depth[i],
                           None if conf is None else conf[i])
                done += 1
            else:
                skipped += 1
    return dict(done=done, skipped=skipped, **({'failed': failed} if failed else {}))


__all__ = ['CacheConfig', 'depth_windows', 'map_intrinsics', 'missing', 'write_depth_cache',
           'write_semantic_cache']
