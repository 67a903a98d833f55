"""Scenes of a plan on Ray actors.

Each actor holds one :class:`~shelfocc.runs.stages.Models` (models built once, reused across
scenes) and runs one scene at a time; it asks Ray for ``gpus_per_worker`` GPUs. A scene that fails
is put back in the queue until ``max_retries`` is spent; an actor that dies (a node failure, a
worker process that exits) is replaced and its scene retried. All workers must see the data root
and the work dir on a shared file system.
"""
from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING

from shelfocc.runs.plan import RunPlan
from shelfocc.runs.stages import Models, SceneOutcome, StageFn, run_scene

if TYPE_CHECKING:
    from shelfocc.runs.runner import Tracker

logger = logging.getLogger(__name__)


class SceneWorker:
    """Ray actor body: models built once, scenes run one at a time."""

    def __init__(self, plan: RunPlan, stage_funcs: Mapping[str, StageFn] | None = None):
        logging.basicConfig(level=logging.INFO)
        self.plan = plan
        self.stage_funcs = stage_funcs
        self.models = Models(plan.cfg)

    def run(self, scene: str) -> SceneOutcome:
        """:func:`~shelfocc.runs.stages.run_scene` on ``scene``."""
        return run_scene(self.plan, scene, self.models, self.stage_funcs)


def run_on_ray(plan: RunPlan, scenes: list, tracker: Tracker, stage_funcs: Mapping[str, StageFn] | None = None,
               address: str | None = None,
               num_workers: int = 2, gpus_per_worker: float | None = None, cpus_per_worker: float = 1.0) -> None:
    """Run ``scenes`` of ``plan`` on Ray actors, reporting each outcome to ``tracker``.

    Args:
        plan: the run's plan (put in the object store once, shared by every actor).
        scenes: scenes to run.
        tracker: the run's :class:`~shelfocc.runs.runner.Tracker`.
        stage_funcs: stage name -> function (default: the standard stages).
        address: Ray cluster address (``auto`` for an existing cluster); None starts a local Ray.
        num_workers: actors (each holds one copy of the models).
        gpus_per_worker: GPUs per actor; None: 1 when the cluster has GPUs and a foundation-model
            stage runs, else 0.
        cpus_per_worker: CPUs per actor.
    """
    if not scenes:
        return
    try:
        import ray
    except ImportError:
        raise ImportError('--launcher ray needs Ray: pip install "ray[default]"') from None
    cfg = plan.cfg
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(num_workers * cpus_per_worker, 1), include_dashboard=False, log_to_driver=False)
    try:
        if gpus_per_worker is None:
            has_gpu = ray.cluster_resources().get('GPU', 0) > 0
            gpus_per_worker = 1.0 if has_gpu and {'semantics', 'depth'} & set(cfg.stages) else 0.0
        worker_cls = ray.remote(num_cpus=cpus_per_worker, num_gpus=gpus_per_worker)(SceneWorker)
        plan_ref = ray.put(plan)
        actors = [worker_cls.remote(plan_ref, stage_funcs) for _ in range(max(1, min(num_workers, len(scenes))))]
        queue, running, idle = list(scenes), {}, list(range(len(actors)))
        while queue or running:
            while queue and idle:
                slot, scene = idle.pop(), queue.pop(0)
                tracker.start(scene)
                running[actors[slot].run.remote(scene)] = (slot, scene)
            done, _ = ray.wait(list(running), num_returns=1)
            slot, scene = running.pop(done[0])
            try:
                out = ray.get(done[0])
            except ray.exceptions.RayActorError as e:               # worker died: replace it
                actors[slot] = worker_cls.remote(plan_ref, stage_funcs)
                out = SceneOutcome(scene, 'failed', f'worker died: {e}', retryable=True)
            except ray.exceptions.RayTaskError as e:
                cause = e.cause if getattr(e, 'cause', None) is not None else e
                out = SceneOutcome(scene, 'failed', str(cause).splitlines()[-1], retryable=True)
            if tracker.record(out):
                queue.append(scene)
            idle.append(slot)
    finally:
        if started:
            ray.shutdown()
