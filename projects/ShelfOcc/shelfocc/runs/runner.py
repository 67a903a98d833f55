"""Running a plan over its scenes: in this process, in a process pool, or on a Ray cluster.

One path for every entry point (``tools/run_pipeline.py`` through :func:`run_pipeline`,
``tools/create_shelfocc_labels.py`` through :func:`run_labels`): :func:`build_plan` reads the info
file once, :func:`execute` runs :func:`~shelfocc.runs.stages.run_scene` on each scene that has work left (a
scene the plan finds complete is recorded here, never dispatched), retries failures up to
``max_retries`` times, and finally, when the run makes labels, writes the label set's infos and
meta once (:func:`~shelfocc.runs.labels.write_outputs`). Every output file is written atomically, so
a failure or a killed worker never leaves a half-written file, and a retry resumes from the
finished files.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from shelfocc.labelgen.config import EngineConfig
from shelfocc.runs.config import PipelineConfig
from shelfocc.runs.labels import write_outputs
from shelfocc.runs.plan import RunPlan, build_plan
from shelfocc.runs.stages import Models, SceneOutcome, StageFn, run_scene

logger = logging.getLogger(__name__)


@dataclass
class RunSummary:
    """Outcome of a run, each list in plan order."""
    order: list = field(default_factory=list)      #: the run's scenes, in plan order
    finished: list = field(default_factory=list)   #: scenes whose stages ran (some of them) and finished
    skipped: list = field(default_factory=list)    #: scenes found complete (nothing to do)
    failed: dict = field(default_factory=dict)     #: scene -> error of its last attempt

    def pipeline_dict(self) -> dict:
        """``{'finished': [...], 'failed': {...}}``; complete scenes count as finished (plan order)."""
        done = set(self.finished) | set(self.skipped)
        return {'finished': [s for s in self.order if s in done], 'failed': dict(self.failed)}


class Tracker:
    """Attempts, retries and the progress bar of a run's scenes."""

    def __init__(self, plan: RunPlan, total: int):
        from tqdm import tqdm
        self.plan = plan
        self.attempts: dict = {}
        self.done: dict = {}
        self.failed: dict = {}
        self.bar = tqdm(total=total, desc='scenes', unit='scene', disable=not plan.cfg.progress)

    def start(self, scene: str) -> None:
        """Count an attempt at ``scene``."""
        self.attempts[scene] = self.attempts.get(scene, 0) + 1

    def record(self, out: SceneOutcome) -> bool:
        """Note an outcome; True when the scene failed and is to be tried again."""
        if out.state != 'failed':
            self.done[out.scene] = out.state
            self.failed.pop(out.scene, None)
            self.bar.update(1)
            return False
        self.failed[out.scene] = out.error
        n = self.attempts.get(out.scene, 1)
        if out.retryable and n <= self.plan.cfg.max_retries:
            logger.warning('scene %s attempt %d failed (%s); retrying', out.scene, n, out.error)
            return True
        logger.error('scene %s failed after %d attempt(s): %s', out.scene, n, out.error)
        self.bar.update(1)
        return False

    def summary(self) -> RunSummary:
        """The :class:`RunSummary` in plan order."""
        self.bar.close()
        order = list(self.plan.frames)
        return RunSummary(order=order, finished=[s for s in order if self.done.get(s) == 'finished'],
                          skipped=[s for s in order if self.done.get(s) == 'skipped'],
                          failed={s: self.failed[s] for s in order if s in self.failed})


def _serial(plan: RunPlan, scenes: list, tracker: Tracker, stage_funcs) -> None:
    models = Models(plan.cfg)
    for scene in scenes:
        while True:
            tracker.start(scene)
            if not tracker.record(run_scene(plan, scene, models, stage_funcs)):
                break


_POOL_WORKER: tuple = ()


def _pool_init(plan: RunPlan, stage_funcs, threads: int) -> None:
    global _POOL_WORKER
    import numba
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    _POOL_WORKER = (plan, Models(plan.cfg), stage_funcs)


def _pool_run(scene: str) -> SceneOutcome:
    plan, models, stage_funcs = _POOL_WORKER
    return run_scene(plan, scene, models, stage_funcs)


def _pool(plan: RunPlan, scenes: list, tracker: Tracker, stage_funcs, workers: int) -> None:
    threads = max(1, (os.cpu_count() or 1) // workers)
    with ProcessPoolExecutor(max_workers=workers, initializer=_pool_init,
                             initargs=(plan, stage_funcs, threads)) as ex:
        def submit(scene):
            tracker.start(scene)
            return ex.submit(_pool_run, scene)
        pending = {submit(s) for s in scenes}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                out = fut.result()
                if tracker.record(out):
                    pending.add(submit(out.scene))


def execute(plan: RunPlan, launcher: str = 'local', workers: int = 1,
            stage_funcs: Mapping[str, StageFn] | None = None, **ray_kwargs: Any) -> RunSummary:
    """Run ``plan``: every selected scene, then (when labels are made) the label set's infos and meta.

    Args:
        plan: from :func:`build_plan`.
        launcher: ``local`` (this process, or ``workers`` processes) or ``ray``.
        workers: local processes (scenes in parallel); 1 runs them in this process.
        stage_funcs: stage name -> function (default :data:`~shelfocc.runs.stages.STAGE_FUNCS`).
        **ray_kwargs: for :func:`shelfocc.runs.ray_launcher.run_on_ray`.
    """
    if launcher not in ('local', 'ray'):
        raise ValueError(f'unknown launcher {launcher!r} (local or ray)')
    todo = plan.todo()
    tracker = Tracker(plan, len(plan.frames))
    # complete scenes: recorded here (their stages skipped), never dispatched
    _serial(plan, [s for s in plan.frames if s not in set(todo)], tracker, stage_funcs)
    if launcher == 'ray':
        from shelfocc.runs.ray_launcher import run_on_ray
        run_on_ray(plan, todo, tracker, stage_funcs, **ray_kwargs)
    elif workers > 1 and len(todo) > 1:
        _pool(plan, todo, tracker, stage_funcs, workers)
    else:
        _serial(plan, todo, tracker, stage_funcs)
    summary = tracker.summary()
    if 'labels' in plan.cfg.stages:
        done = summary.finished + summary.skipped
        write_outputs(plan, done, quality=_quality(plan, done) if plan.cfg.estimate_quality else None)
    return summary


def _quality(plan: RunPlan, scenes: Sequence[str]) -> dict | None:
    """The GT-free estimate of the finished ``scenes`` for ``meta.json`` (None when there are none), on
    the plan's parsed frames: the info file is not read again."""
    if not scenes:
        return None
    from shelfocc.labelgen.quality import meta_record
    cfg = plan.cfg
    return meta_record({s: plan.frames[s] for s in scenes}, cfg.depth_root, cfg.semantic_root, cfg.label_dir)


def run_pipeline(cfg: PipelineConfig, scenes: Sequence[str] | None = None, launcher: str = 'local',
                 workers: int = 1, stage_funcs: Mapping[str, StageFn] | None = None, **ray_kwargs: Any) -> dict:
    """Run every stage of ``cfg`` over ``scenes`` (default: all scenes of the info file).

    Returns ``{'finished': [...], 'failed': {scene: error}}`` (complete scenes count as finished).
    See :func:`execute` for the arguments.
    """
    plan = build_plan(cfg, scenes)
    return execute(plan, launcher, workers=workers, stage_funcs=stage_funcs, **ray_kwargs).pipeline_dict()


def run_local(cfg: PipelineConfig, scenes: Sequence[str] | None = None, workers: int = 1,
              stage_funcs: Mapping[str, StageFn] | None = None) -> dict:
    """:func:`run_pipeline` in this process (``workers`` > 1: a process pool)."""
    return run_pipeline(cfg, scenes, 'local', workers=workers, stage_funcs=stage_funcs)


def run_ray(cfg: PipelineConfig, scenes: Sequence[str] | None = None,
            stage_funcs: Mapping[str, StageFn] | None = None, **ray_kwargs: Any) -> dict:
    """:func:`run_pipeline` on Ray actors (see :func:`shelfocc.runs.ray_launcher.run_on_ray`)."""
    return run_pipeline(cfg, scenes, 'ray', stage_funcs=stage_funcs, **ray_kwargs)


def run_labels(data_root: str, info_file: str, depth_root: str, semantic_root: str, out_dir: str,
               cfg: EngineConfig, scenes: Sequence[str] | None = None, workers: int = 1, overwrite: bool = False,
               progress: bool = True, estimate_quality: bool = False) -> dict:
    """The label engine over the scenes of an info file: the ``labels`` stage alone, ``out_dir``
    being both the label folder and the work dir (``gts/``, ``status/``, ``shelfocc_infos.pkl``,
    ``meta.json``).

    Finished scenes with the same configuration are skipped unless ``overwrite``; a different
    configuration in an existing ``out_dir`` is refused (use another ``out_dir`` or ``overwrite``).
    A scene that fails is recorded as failed with its error and the run goes on (no retry).

    Args:
        data_root: root the infos' image paths are relative to.
        info_file: v2-style info pickle.
        depth_root, semantic_root: the cache roots.
        out_dir: output folder.
        cfg: label engine configuration.
        scenes: scene names to label (default: all).
        workers: scenes labelled in parallel processes.
        overwrite: redo finished scenes.
        progress: a tqdm bar over scenes.
        estimate_quality: record the GT-free label-quality estimate in ``meta.json``.

    Returns:
        ``{'finished': [...], 'skipped': [...], 'failed': {scene: error}}`` (skipped: found complete).
    """
    run = PipelineConfig(data_root=data_root, info_file=info_file, work_dir=out_dir, semantic_root=semantic_root,
                         depth_root=depth_root, label_dir=out_dir, stages=('labels',), engine=cfg,
                         overwrite=overwrite, max_retries=0, progress=progress,
                         estimate_quality=estimate_quality)
    summary = execute(build_plan(run, scenes), 'local', workers=workers)
    return {'finished': summary.finished, 'skipped': summary.skipped, 'failed': summary.failed}
