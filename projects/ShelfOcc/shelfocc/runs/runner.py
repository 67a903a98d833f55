"""Running the pipeline over scenes: in this process (``local``) or on a Ray cluster (``ray``).

Scenes are independent units. A scene runs its stages in order (semantics, depth, labels), each
skipped when complete, and records progress in ``<work_dir>/status/<scene>.json``. A failed scene
is retried up to ``max_retries`` times; every output file is written atomically, so a failure or a
killed worker never leaves a half-written file, and a retry resumes from the finished files. With
Ray, each worker is an actor holding its models across scenes; it asks Ray for
``gpus_per_worker`` GPUs when the cluster has GPUs.
"""
from __future__ import annotations

import logging
import traceback

from shelfocc.fileio import InputError
from shelfocc.runs.config import PipelineConfig
from shelfocc.runs.stages import Models, remove_stale_temporaries, run_stage, scene_records
from shelfocc.runs.status import SceneStatus

logger = logging.getLogger(__name__)


def run_scene(cfg: PipelineConfig, scene: str, models: Models) -> dict:
    """All stages of one scene; returns its status dict, raises on failure (status says failed)."""
    status = SceneStatus(cfg.work_dir, scene)
    stage = 'records'
    try:
        records = scene_records(cfg, scene)
        remove_stale_temporaries(cfg, scene, records)
        for stage in cfg.stages:
            status.stage(stage, 'running')
            status.stage(stage, **run_stage(stage, cfg, scene, models, records, status.attempt))
    except Exception as e:  # recorded, then re-raised for the launcher's retry
        status.stage(stage, 'failed', error=str(e), traceback=traceback.format_exc())
        status.finish('failed', error=f'{stage}: {e}')
        raise
    status.finish('finished')
    return status.data


def _finalize(cfg: PipelineConfig, scenes, summary) -> None:
    """Let the label engine write its combined infos and meta over every finished scene."""
    if 'labels' not in cfg.stages or not summary['finished']:
        return
    from shelfocc.labelgen.runner import run_labels
    from shelfocc.runs.stages import engine_config
    run_labels(cfg.data_root, cfg.info_file, cfg.depth_root, cfg.semantic_root, cfg.label_dir,
               engine_config(cfg), scenes=summary['finished'], workers=1, overwrite=False, progress=False)


def all_scenes(cfg: PipelineConfig) -> list:
    from shelfocc.foundation.records import load_info_list, scenes_of
    return scenes_of(load_info_list(cfg.info_file))


def run_local(cfg: PipelineConfig, scenes=None) -> dict:
    """Scenes one after another in this process; returns ``{'finished': [...], 'failed': {scene: err}}``."""
    from tqdm import tqdm
    scenes = list(scenes or all_scenes(cfg))
    models = Models(cfg)
    summary = {'finished': [], 'failed': {}}
    for scene in tqdm(scenes, desc='scenes', unit='scene', disable=not cfg.progress):
        for attempt in range(cfg.max_retries + 1):
            try:
                run_scene(cfg, scene, models)
                summary['finished'].append(scene)
                summary['failed'].pop(scene, None)
                break
            except (InputError, FileNotFoundError) as e:          # bad data: retrying will not help
                summary['failed'][scene] = str(e)
                logger.error('scene %s failed: %s', scene, e)
                break
            except Exception as e:  # any other failure: log, retry, then go on with the next scene
                summary['failed'][scene] = str(e)
                logger.error('scene %s attempt %d failed: %s', scene, attempt + 1, e)
    _finalize(cfg, scenes, summary)
    return summary


def run_ray(cfg: PipelineConfig, scenes=None, address: str | None = None, num_workers: int = 2,
            gpus_per_worker: float | None = None, cpus_per_worker: float = 1.0) -> dict:
    """Scenes distributed over Ray actors; same summary as :func:`run_local`.

    Args:
        address: Ray cluster address (``auto`` for an existing cluster); None starts a local Ray.
        num_workers: actors (each holds one copy of the models).
        gpus_per_worker: GPUs per actor; None: 1 when the cluster has GPUs and a foundation-model
            stage runs, else 0.
        cpus_per_worker: CPUs per actor.
    """
    try:
        import ray
    except ImportError:
        raise ImportError('--launcher ray needs Ray: pip install "ray[default]"') from None
    from tqdm import tqdm
    scenes = list(scenes or all_scenes(cfg))
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(num_workers * cpus_per_worker, 1), include_dashboard=False,
                     log_to_driver=False)
    try:
        has_gpu = ray.cluster_resources().get('GPU', 0) > 0
        needs_gpu = bool({'semantics', 'depth'} & set(cfg.stages))
        if gpus_per_worker is None:
            gpus_per_worker = 1.0 if has_gpu and needs_gpu else 0.0
        worker_cls = ray.remote(num_cpus=cpus_per_worker, num_gpus=gpus_per_worker)(_SceneWorker)
        n = max(1, min(num_workers, len(scenes)))
        actors = [worker_cls.remote(cfg) for _ in range(n)]
        attempts = {s: 0 for s in scenes}
        queue, running, idle = list(scenes), {}, list(range(n))
        summary = {'finished': [], 'failed': {}}
        bar = tqdm(total=len(scenes), desc='scenes', unit='scene', disable=not cfg.progress)
        while queue or running:
            while queue and idle:
                slot, scene = idle.pop(), queue.pop(0)
                attempts[scene] += 1
                running[actors[slot].run.remote(scene)] = (slot, scene)
            done, _ = ray.wait(list(running), num_returns=1)
            slot, scene = running.pop(done[0])
            try:
                ray.get(done[0])
                summary['finished'].append(scene)
                summary['failed'].pop(scene, None)
                bar.update(1)
            except ray.exceptions.RayActorError as e:               # worker died: replace it
                actors[slot] = worker_cls.remote(cfg)
                _retry_or_fail(cfg, scene, attempts, queue, summary, bar, f'worker died: {e}')
            except ray.exceptions.RayTaskError as e:
                cause = e.cause if getattr(e, 'cause', None) is not None else e
                _retry_or_fail(cfg, scene, attempts, queue, summary, bar, str(cause).splitlines()[-1])
            idle.append(slot)
        bar.close()
    finally:
        if started:
            ray.shutdown()
    _finalize(cfg, scenes, summary)
    return summary


def _retry_or_fail(cfg, scene, attempts, queue, summary, bar, error):
    summary['failed'][scene] = error
    if attempts[scene] <= cfg.max_retries:
        logger.warning('scene %s attempt %d failed (%s); retrying', scene, attempts[scene], error)
        queue.append(scene)
    else:
        logger.error('scene %s failed after %d attempts: %s', scene, attempts[scene], error)
        bar.update(1)


class _SceneWorker:
    """Ray actor body: models built once, scenes run one at a time."""

    def __init__(self, cfg: PipelineConfig):
        logging.basicConfig(level=logging.INFO)
        self.cfg = cfg
        self.models = Models(cfg)

    def run(self, scene: str) -> dict:
        return run_scene(self.cfg, scene, self.models)


def run_pipeline(cfg: PipelineConfig, scenes=None, launcher: str = 'local', **ray_kwargs) -> dict:
    """Run every stage of ``cfg`` over ``scenes`` (default: all scenes of the info file)."""
    if launcher == 'local':
        return run_local(cfg, scenes)
    if launcher == 'ray':
        return run_ray(cfg, scenes, **ray_kwargs)
    raise ValueError(f'unknown launcher {launcher!r} (local or ray)')
