"""The label engine's two writes: one scene's label files, and the label set's infos and meta.

Output layout under the label folder (``label_dir``; the output folder of the label tool)::

    gts/<scene_name>/<token>/labels.npz   Occ3D labels of each keyframe (:func:`label_scene`,
                                          :func:`label_file`)
    shelfocc_infos.pkl                    the input infos of finished scenes, occ_path -> gts/...
    meta.json                             full config, its grid and class list, input roots, package
                                          version, scenes (and, with ``tracking``, its counts per scene)
                                          (both :func:`write_outputs`, once at the end of a run)
"""
from __future__ import annotations

import datetime
import logging
import os
from collections import deque
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

from threadpoolctl import threadpool_limits

from shelfocc.core.grid import VoxelGrid
from shelfocc.fileio import save_labels, write_json, write_pickle
from shelfocc.fileio.infos import Frame
from shelfocc.fileio.paths import LABELS_SUBDIR, label_path, occ_rel_path
from shelfocc.labelgen.config import EngineConfig
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.runs.memory import return_freed_arrays
from shelfocc.runs.status import read_status
from shelfocc.version import __version__

if TYPE_CHECKING:
    from shelfocc.runs.plan import RunPlan

logger = logging.getLogger(__name__)

OUT_INFOS = 'shelfocc_infos.pkl'
_WRITES_IN_FLIGHT = 2  # label files queued for the writer thread at most (3 x 640,000 bytes each)
OUT_META = 'meta.json'


def label_file(label_dir: str, scene: str, token: str) -> str:
    """``<label_dir>/gts/<scene>/<token>/labels.npz``: a keyframe's labels in a label folder."""
    return label_path(os.path.join(label_dir, LABELS_SUBDIR), scene, token)


def label_scene(engine: EngineConfig, depth_root: str, semantic_root: str, label_dir: str, scene: str,
                frames: Sequence[Frame], labeler: SceneLabeler | None = None) -> dict:
    """Label one scene with :class:`SceneLabeler` and write every keyframe's ``labels.npz``.

    Args:
        engine: validated label engine configuration.
        depth_root, semantic_root: the cache roots.
        label_dir: label folder; files go to ``<label_dir>/gts/<scene>/<token>/labels.npz``.
        scene: scene name.
        frames: the scene's parsed frames, in time order.
        labeler: the labeler to use, built from ``engine`` and the same roots (e.g. with a diagnostics hook set);
            default a new one.

    Returns:
        ``{token: per-frame statistics}``. Raises on bad input (files written so far stay: each is
        complete, and the scene's status says it is not).
    """
    return_freed_arrays()  # the engine's freed arrays leave the process (see shelfocc.runs.memory)
    labeler = labeler or SceneLabeler(engine, depth_root, semantic_root)
    stats = {}
    # the compression and the write of a keyframe's file run on a thread of their own while the engine labels
    # the next keyframes (at most _WRITES_IN_FLIGHT files queued); each file is written atomically, and an error
    # of either side is raised here once the writes already queued have ended
    pending: deque = deque()
    # numpy's BLAS serves the engine small products only; its threads, spinning between calls, would take the
    # cores numba's kernels run on (system time -1.2 s on a 40-frame run, two A/B pairs)
    with ThreadPoolExecutor(1, thread_name_prefix='shelfocc-write') as writer, threadpool_limits(1, user_api='blas'):
        for frame, labels, frame_stats in labeler.label_scene(frames):
            pending.append(writer.submit(save_labels, label_file(label_dir, scene, frame.token), **labels,
                                         num_classes=labeler.classes.num_classes))
            stats[frame.token] = frame_stats
            while len(pending) > _WRITES_IN_FLIGHT or (pending and pending[0].done()):
                pending.popleft().result()
        while pending:
            pending.popleft().result()
    return stats


def target_record(engine: EngineConfig) -> dict:
    """``meta.json``'s record of what the labels are: ``preset``, ``grid`` (``pc_range``, ``voxel_size``,
    ``shape``) and ``classes`` (``names`` by label id, ``free``, ``dynamic``, the ``averaged`` classes)."""
    return {'preset': engine.target.preset, 'grid': VoxelGrid(engine.pc_range, engine.voxel_size).to_dict(),
            'classes': engine.target.class_set(engine.dynamic.classes).to_dict()}


def tracking_counts(work_dir: str, scenes: Sequence[str]) -> dict:
    """``meta.json``'s ``tracking`` record: per scene the tracked accumulation's counts (the ``tracking_*``
    stats of the scene's first frame in its status record; one sequence per scene), and their ``total``."""
    per = {}
    for scene in scenes:
        frame_stats = (read_status(work_dir, scene) or {}).get('frame_stats') or {}
        first = next(iter(frame_stats.values()), {}) if isinstance(frame_stats, dict) else {}
        per[scene] = {k[len('tracking_'):]: v for k, v in first.items()
                      if k.startswith('tracking_') and isinstance(v, int)}
    total: dict = {}
    for counts in per.values():
        for k, v in counts.items():
            total[k] = total.get(k, 0) + v
    return {'scenes': per, 'total': total}


def write_outputs(plan: RunPlan, finished: Iterable[str], quality: dict | None = None) -> list:
    """Write ``shelfocc_infos.pkl`` and ``meta.json`` over every scene whose labels are complete.

    Args:
        plan: the run's :class:`~shelfocc.runs.plan.RunPlan`.
        finished: selected scenes whose labels this run finished or found complete; scenes of the
            info file outside the run count when the plan found their labels complete.
        quality: optional GT-free label-quality estimate to record as ``meta.json``'s
            ``label_quality`` (:func:`shelfocc.labelgen.quality.meta_record`; opt-in, off by default).

    Returns:
        The scenes written, in info-file order.
    """
    cfg, chash = plan.cfg, plan.config_hash
    finished = set(finished)
    scenes = [s for s in plan.scene_names
              if (s in finished if s in plan.frames else 'labels' in plan.complete.get(s, ()))]
    keep = set(scenes)
    data_list = []
    for info in plan.infos:
        if info.get('scene_name') in keep:
            new = dict(info)
            new['occ_path'] = occ_rel_path(info['scene_name'], info['token'])
            data_list.append(new)
    meta = dict(plan.metainfo)
    meta['shelfocc'] = {'version': __version__, 'config_hash': chash, 'labels_root': LABELS_SUBDIR}
    write_pickle(os.path.join(cfg.label_dir, OUT_INFOS), {'metainfo': meta, 'data_list': data_list})
    write_json(os.path.join(cfg.label_dir, OUT_META), {
        'generator': 'shelfocc', 'version': __version__, 'format': 'occ3d-nuscenes',
        'config_hash': chash, 'config': plan.engine.to_dict(), **target_record(plan.engine),
        'inputs': {'data_root': os.path.abspath(cfg.data_root), 'info_file': os.path.abspath(cfg.info_file),
                   'depth_root': os.path.abspath(cfg.depth_root),
                   'semantic_root': os.path.abspath(cfg.semantic_root)},
        'scenes_finished': scenes,
        **({'label_quality': quality} if quality is not None else {}),
        **({'tracking': tracking_counts(cfg.work_dir, scenes)} if plan.engine.tracking.enabled else {}),
        'written': datetime.datetime.now().isoformat(timespec='seconds')})
    logger.info('%s: infos and meta of %d finished scenes', cfg.label_dir, len(scenes))
    return scenes
