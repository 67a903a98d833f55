"""The stages of one scene (semantic cache, depth cache, labels) and :func:`run_scene`.

A stage is a function ``stage(plan, scene, models) -> dict``: it does its work for one scene (or
finds it complete and returns ``state: skipped``) and returns the entry of the scene's status
record. :data:`STAGE_FUNCS` maps the names of :data:`~shelfocc.runs.config.STAGES` to them; a run
can be given another mapping (tests wrap a stage to make it fail). Models are built lazily, once
per :class:`Models` holder (one per process or Ray actor), and reused across scenes.
"""
from __future__ import annotations

import glob
import logging
import os
import time
import traceback
from collections.abc import Callable, Mapping
from typing import NamedTuple

from shelfocc.fileio import InputError
from shelfocc.fileio.integrity import file_digest
from shelfocc.fileio.paths import DEPTH_EXT, INSTANCE_EXT, SEMANTIC_EXT
from shelfocc.foundation.base import DepthEstimator, Segmenter
from shelfocc.runs.config import PipelineConfig
from shelfocc.runs.labels import label_file, label_scene
from shelfocc.runs.plan import RunPlan, cache_files, class_map_of, damaged_caches, stage_cache_files
from shelfocc.runs.status import SceneStatus, status_path

logger = logging.getLogger(__name__)


class Models:
    """Lazily built foundation models of one worker."""

    def __init__(self, cfg: PipelineConfig):
        self.cfg = cfg
        self._segmenter = None
        self._depth = None

    @property
    def segmenter(self) -> Segmenter:
        """The GroundedSAM segmenter (built on first use), its vocabulary checked against (and by default
        the shipped one of) the label engine's class list."""
        if self._segmenter is None:
            from shelfocc.foundation.grounded_sam import GroundedSAM
            from shelfocc.foundation.vocabulary import load_vocabulary
            from shelfocc.runs.config import engine_config
            classes = engine_config(self.cfg).target.class_set()
            self._segmenter = GroundedSAM(self.cfg.semantics, load_vocabulary(self.cfg.semantics.vocabulary, classes))
        return self._segmenter

    @property
    def depth(self) -> DepthEstimator:
        """The depth estimator (built on first use)."""
        if self._depth is None:
            from shelfocc.foundation import build_depth_estimator
            kw = {} if self.cfg.depth_window is None or self.cfg.depth_model != 'mapanything' \
                else {'window': self.cfg.depth_window}
            self._depth = build_depth_estimator(self.cfg.depth_model, self.cfg.depth_checkpoint,
                                                device=self.cfg.device, **kw)
        return self._depth


def _cache_cfg(cfg: PipelineConfig, root: str):
    from shelfocc.foundation.caches import CacheConfig
    return CacheConfig(data_root=cfg.data_root, out_root=root, map_size=cfg.map_size,
                       map_scale=cfg.map_scale, overwrite=cfg.overwrite, progress=cfg.progress)


def cache_stage(plan: RunPlan, scene: str, models: Models, stage: str) -> dict:
    """Write the scene's ``semantics`` (GroundedSAM) or ``depth`` cache.

    Files a resume must not trust (:func:`~shelfocc.runs.plan.damaged_caches`: not whole, or not the
    file the stage wrote by the size and CRC-32 its status entry keeps) are removed and made again;
    the entry keeps those of every cache file of the scene (``files``). An image that cannot be read
    fails the stage (:class:`InputError` naming it) after the others are written.
    """
    cfg = plan.cfg
    root = cfg.semantic_root if stage == 'semantics' else cfg.depth_root
    paths = stage_cache_files(plan.frames[scene], stage, root, plan.previous.get(scene))
    prev = ((plan.previous.get(scene) or {}).get('stages') or {}).get(stage) or {}
    if plan.skip(scene, stage):
        return dict(state='skipped', images=sum(len(f.cameras) for f in plan.frames[scene]),
                    **({'files': prev['files']} if 'files' in prev else {}))
    from shelfocc.foundation.caches import write_depth_cache, write_semantic_cache
    if not cfg.overwrite:
        for path, why in damaged_caches(plan.previous.get(scene), stage, paths, root).items():
            # a damaged instance map takes its class map along: the class map marks the image done
            for p in (path, class_map_of(path)):
                if p is not None and os.path.lexists(p) and not os.path.isdir(p):
                    logger.warning('%s: %s; removed and made again', p, why)
                    os.remove(p)
    if stage == 'semantics':
        counts = write_semantic_cache(plan.records(scene), models.segmenter, _cache_cfg(cfg, root))
    else:
        counts = write_depth_cache(plan.records(scene), models.depth, _cache_cfg(cfg, root))
    failed = counts.pop('failed', {})
    if failed:
        raise InputError(f'{len(failed)} images not readable, first {next(iter(failed.values()))}')
    files = {os.path.relpath(p, root): file_digest(p) for p in stage_cache_files(plan.frames[scene], stage, root)}
    return dict(state='finished', files=files, **counts)


def semantics_stage(plan: RunPlan, scene: str, models: Models) -> dict:
    """Write the scene's semantic cache (GroundedSAM), :func:`cache_stage`."""
    return cache_stage(plan, scene, models, 'semantics')


def depth_stage(plan: RunPlan, scene: str, models: Models) -> dict:
    """Write the scene's depth cache, :func:`cache_stage`."""
    return cache_stage(plan, scene, models, 'depth')


def labels_stage(plan: RunPlan, scene: str, models: Models = None) -> dict:
    """Label the scene (:func:`~shelfocc.runs.labels.label_scene`); its ``frame_stats`` go to the
    top of the status record (a skipped scene keeps those of the attempt that made its labels), and
    the stage entry keeps each label file's size and CRC-32 (``files``), which the next plan checks
    before it trusts the files."""
    frames = plan.frames[scene]
    if plan.skip(scene, 'labels'):
        prev = plan.previous.get(scene) or {}
        files = ((prev.get('stages') or {}).get('labels') or {}).get('files')
        return dict(state='skipped', frames=len(frames), frame_stats=prev.get('frame_stats') or {},
                    **({'files': files} if files is not None else {}))
    cfg = plan.cfg
    stats = label_scene(plan.engine, cfg.depth_root, cfg.semantic_root, cfg.label_dir, scene, frames)
    files = {f.token: file_digest(label_file(cfg.label_dir, scene, f.token)) for f in frames}
    return dict(state='finished', frames=len(frames), frame_stats=stats, files=files)


StageFn = Callable[[RunPlan, str, Models], dict]

STAGE_FUNCS: dict = {'semantics': semantics_stage, 'depth': depth_stage, 'labels': labels_stage}


class SceneOutcome(NamedTuple):
    """What a worker reports of one scene (picklable: it crosses process boundaries)."""
    scene: str
    state: str                 #: finished | skipped (every stage was complete) | failed
    error: str | None = None   #: '<stage>: <message>' when failed
    retryable: bool = False    #: a failure a retry may mend (not bad input data)


def run_scene(plan: RunPlan, scene: str, models: Models, stage_funcs: Mapping[str, StageFn] | None = None
              ) -> SceneOutcome:
    """Run the stages of ``plan`` on one scene, recording each in its status record.

    An exception of a stage is recorded (``state: failed``, error and traceback, in the stage entry
    and at the top of the record) and returned as a failed :class:`SceneOutcome`; stages after it
    do not run. ``KeyboardInterrupt`` and ``SystemExit`` pass through (the record stays
    ``running``, as after a killed worker).
    """
    funcs = STAGE_FUNCS if stage_funcs is None else stage_funcs
    try:
        status = SceneStatus(plan.cfg.work_dir, scene, plan.config_hash, frames=len(plan.frames[scene]))
    except OSError as e:   # the record cannot be written (a directory in its place, a full disk)
        error = f'status: cannot write the status record ({e})'
        logger.warning('scene %s failed: %s', scene, error)
        return SceneOutcome(scene, 'failed', error, retryable=False)
    stage = None
    try:
        remove_stale_temporaries(plan, scene)
        for stage in plan.cfg.stages:
            status.stage(stage, 'running')
            t0 = time.perf_counter()
            entry = dict(funcs[stage](plan, scene, models))
            entry['seconds'] = round(time.perf_counter() - t0, 2)
            frame_stats = entry.pop('frame_stats', None)
            if frame_stats is not None:
                status.data['frame_stats'] = frame_stats
            status.stage(stage, **entry)
            logger.info('scene %s: %s %s in %.1f s', scene, stage, entry['state'], entry['seconds'])
    except Exception as e:  # recorded; the launcher retries or goes on with the next scene
        tb = traceback.format_exc()
        error = f'{stage or "setup"}: {e}'
        if stage is not None:
            status.stage(stage, 'failed', error=str(e), traceback=tb)
        status.finish('failed', error=error, traceback=tb)
        logger.warning('scene %s attempt %d failed: %s', scene, status.attempt, error)
        return SceneOutcome(scene, 'failed', error, retryable=not isinstance(e, (InputError, FileNotFoundError)))
    status.finish('finished')
    skipped = all(e['state'] == 'skipped' for e in status.data['stages'].values())
    return SceneOutcome(scene, 'skipped' if skipped else 'finished')


def _temporaries(path: str) -> str:
    """Glob pattern of the temporaries of ``path`` (:func:`shelfocc.fileio.atomic_path` names)."""
    folder, name = os.path.split(path)
    return os.path.join(glob.escape(folder), f'.{glob.escape(name)}.*.tmp')


def remove_stale_temporaries(plan: RunPlan, scene: str) -> int:
    """Delete temporary files a killed attempt of ``scene`` left beside its outputs.

    ``shelfocc.fileio`` writes ``.<name>.<random>.tmp`` and renames it; only a process killed between
    the two leaves one. A scene runs on one worker at a time, so its own temporaries are safe to remove;
    only the outputs of the run's stages are looked at (a cache that is only read may be in the
    middle of being written by someone else).
    """
    cfg, frames = plan.cfg, plan.frames[scene]
    outputs = [status_path(cfg.work_dir, scene)]
    # the semantic stage writes instance maps (a segmenter that has them) beside the class maps
    for stage, root, exts in (('semantics', cfg.semantic_root, (SEMANTIC_EXT, INSTANCE_EXT)),
                              ('depth', cfg.depth_root, (DEPTH_EXT,))):
        if stage in cfg.stages:
            for ext in exts:
                outputs += cache_files(frames, root, ext)
    pats = [_temporaries(path) for path in outputs]
    if 'labels' in cfg.stages:
        pats.append(os.path.join(glob.escape(plan.label_root), glob.escape(scene), '*', '.*.tmp'))
    n = 0
    for pat in pats:
        for p in glob.glob(pat):
            os.remove(p)
            n += 1
    if n:
        logger.warning('scene %s: removed %d temporary files of an interrupted attempt', scene, n)
    return n
