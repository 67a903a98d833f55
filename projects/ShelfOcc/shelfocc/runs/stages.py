"""The three stages of one scene: semantic cache, depth cache, label engine.

Each stage is skipped when its outputs for the scene are complete (and ``overwrite`` is off);
models are built once per :class:`Models` holder (one per process or Ray worker) and reused
across scenes.
"""
from __future__ import annotations

import logging
import os
import time

from shelfocc.foundation import build_depth_estimator, image_records, load_info_list
from shelfocc.foundation.caches import (DEPTH_EXT, SEMANTIC_EXT, CacheConfig, missing, write_depth_cache,
                                 write_semantic_cache)
from shelfocc.foundation.grounded_sam import GroundedSAM
from shelfocc.foundation.records import cache_path
from shelfocc.runs.config import PipelineConfig

logger = logging.getLogger(__name__)


class Models:
    """Lazily built foundation models of one worker."""

    def __init__(self, cfg: PipelineConfig):
        self.cfg = cfg
        self._segmenter = None
        self._depth = None

    @property
    def segmenter(self):
        if self._segmenter is None:
            self._segmenter = GroundedSAM(self.cfg.semantics)
        return self._segmenter

    @property
    def depth(self):
        if self._depth is None:
            kw = {} if self.cfg.depth_window is None or self.cfg.depth_model != 'mapanything' \
                else {'window': self.cfg.depth_window}
            self._depth = build_depth_estimator(self.cfg.depth_model, self.cfg.depth_checkpoint,
                                                device=self.cfg.device, **kw)
        return self._depth


def scene_records(cfg: PipelineConfig, scene: str) -> list:
    infos = load_info_list(cfg.info_file)
    return image_records(infos, cfg.data_root, scenes=[scene], where=cfg.info_file)


def _cache_cfg(cfg: PipelineConfig, root: str) -> CacheConfig:
    return CacheConfig(data_root=cfg.data_root, out_root=root, map_size=cfg.map_size,
                       map_scale=cfg.map_scale, overwrite=cfg.overwrite, progress=cfg.progress)


def semantics_stage(cfg: PipelineConfig, scene: str, models: Models, records=None) -> dict:
    records = records if records is not None else scene_records(cfg, scene)
    if not cfg.overwrite and not missing(records, cfg.semantic_root, SEMANTIC_EXT):
        return dict(state='skipped', images=len(records))
    counts = write_semantic_cache(records, models.segmenter, _cache_cfg(cfg, cfg.semantic_root))
    return dict(state='finished', **counts)


def depth_stage(cfg: PipelineConfig, scene: str, models: Models, records=None, attempt: int = 1) -> dict:
    records = records if records is not None else scene_records(cfg, scene)
    if attempt <= int(cfg.inject_failures.get(scene, 0)):
        if cfg.inject_kind == 'exit':
            logger.error('scene %s: injected worker exit (attempt %d)', scene, attempt)
            os._exit(17)
        raise RuntimeError(f'scene {scene}: injected failure (attempt {attempt})')
    if not cfg.overwrite and not missing(records, cfg.depth_root, DEPTH_EXT):
        return dict(state='skipped', images=len(records))
    counts = write_depth_cache(records, models.depth, _cache_cfg(cfg, cfg.depth_root))
    return dict(state='finished', **counts)


def engine_config(cfg: PipelineConfig):
    from shelfocc.labelgen.config import build_config
    return build_config(cfg.engine_config, dict(cfg.engine_overrides) or None)


def labels_stage(cfg: PipelineConfig, scene: str, models: Models = None, records=None) -> dict:
    """Run the label engine on one scene (its own resumable runner: a finished scene is skipped)."""
    from shelfocc.labelgen.runner import run_labels
    summary = run_labels(cfg.data_root, cfg.info_file, cfg.depth_root, cfg.semantic_root, cfg.label_dir,
                         engine_config(cfg), scenes=[scene], workers=1, overwrite=cfg.overwrite,
                         progress=False)
    if summary['failed']:
        raise RuntimeError(f'scene {scene}: label engine failed: {summary["failed"][scene]}')
    return dict(state='skipped' if scene in summary['skipped'] else 'finished')


STAGE_FUNCS = {'semantics': semantics_stage, 'depth': depth_stage, 'labels': labels_stage}


def run_stage(name: str, cfg: PipelineConfig, scene: str, models: Models, records, attempt: int) -> dict:
    t0 = time.perf_counter()
    if name == 'depth':
        out = depth_stage(cfg, scene, models, records, attempt=attempt)
    else:
        out = STAGE_FUNCS[name](cfg, scene, models, records)
    out['seconds'] = round(time.perf_counter() - t0, 2)
    logger.info('scene %s: %s %s in %.1f s', scene, name, out['state'], out['seconds'])
    return out


def remove_stale_temporaries(cfg: PipelineConfig, scene: str, records) -> int:
    """Delete temporary files a killed attempt of ``scene`` left beside its outputs.

    ``shelfocc.fileio`` writes ``.<name>.<random>.tmp`` and renames it; only a process killed between the
    two leaves one. A scene runs on one worker at a time, so its own temporaries are safe to remove.
    """
    import glob
    n = 0
    pats = []
    for root, ext in ((cfg.semantic_root, SEMANTIC_EXT), (cfg.depth_root, DEPTH_EXT)):
        for r in records:
            path = cache_path(root, r.rel, ext)
            pats.append(os.path.join(os.path.dirname(path), f'.{os.path.basename(path)}.*.tmp'))
    pats.append(os.path.join(cfg.label_dir, 'gts', glob.escape(scene), '*', '.*.tmp'))
    for pat in pats:
        for p in glob.glob(pat):
            os.remove(p)
            n += 1
    if n:
        logger.warning('scene %s: removed %d temporary files of an interrupted attempt', scene, n)
    return n
