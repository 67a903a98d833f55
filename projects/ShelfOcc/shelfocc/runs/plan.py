"""The plan of a run: the info file read and parsed once, and what is already complete.

:func:`build_plan` is the only place a run reads its info file. It parses the selected scenes into
time-ordered :class:`~shelfocc.fileio.infos.Frame` lists (the same parse for the caches and the
label engine), reads every scene's status record once, and decides per scene which stages are
complete; the plan then travels to every worker (a pool process or a Ray actor), so no worker
reads or parses the info file again.
"""
from __future__ import annotations

import json
import logging
import os
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from shelfocc.core.classes import CLASS_SETS
from shelfocc.fileio import InputError, load_json
from shelfocc.fileio.infos import Frame, group_scenes, load_infos
from shelfocc.fileio.integrity import file_digest, intact
from shelfocc.fileio.paths import DEPTH_EXT, INSTANCE_EXT, LABELS_SUBDIR, SEMANTIC_EXT, check_file_entry, label_path
from shelfocc.labelgen.config import EngineConfig, config_hash
from shelfocc.runs.config import PipelineConfig, engine_config
from shelfocc.runs.status import read_status
from shelfocc.version import __version__

logger = logging.getLogger(__name__)

#: Stage entry states that leave the stage's outputs complete.
DONE_STATES = ('finished', 'skipped')


@dataclass
class RunPlan:
    """Everything a worker needs to run scenes; picklable.

    Attributes:
        cfg: the run's settings.
        engine: the validated label engine configuration.
        config_hash: :func:`~shelfocc.labelgen.config.config_hash` of ``engine``.
        metainfo: ``metainfo`` of the info file.
        infos: its ``data_list`` (every scene, for the output writer).
        scene_names: every scene of the info file, in first-appearance order.
        frames: the selected scenes, parsed, each sorted by timestamp.
        complete: scene -> stages whose outputs were complete when the plan was made (every scene
            of the info file; for unselected scenes only ``labels`` is looked at).
        previous: scene -> its status record when the plan was made (selected scenes).
    """

    cfg: PipelineConfig
    engine: EngineConfig
    config_hash: str
    metainfo: dict
    infos: list
    scene_names: list
    frames: OrderedDict[str, list[Frame]]
    complete: dict = field(default_factory=dict)
    previous: dict = field(default_factory=dict)

    @property
    def label_root(self) -> str:
        """``<label_dir>/gts``: the root of the per-frame label files."""
        return os.path.join(self.cfg.label_dir, LABELS_SUBDIR)

    def skip(self, scene: str, stage: str) -> bool:
        """Whether ``stage`` of ``scene`` is complete and ``overwrite`` is off."""
        return not self.cfg.overwrite and stage in self.complete.get(scene, ())

    def todo(self) -> list:
        """Selected scenes with some stage of the run still to do, in plan order."""
        return [s for s in self.frames if not all(self.skip(s, st) for st in self.cfg.stages)]

    def records(self, scene: str) -> list:
        """The foundation-model :class:`~shelfocc.foundation.base.ImageRecord` list of ``scene``."""
        from shelfocc.foundation.records import frame_records
        return frame_records({scene: self.frames[scene]})


def cache_files(frames: Iterable[Frame], root: str, ext: str) -> list:
    """The cache file of every camera of ``frames`` under ``root`` (the paths the engine reads)."""
    return [cam.cache_path(root, '.' + ext) for f in frames for cam in f.cameras]


def stage_cache_files(frames: Iterable[Frame], stage: str, root: str, record: dict | None = None) -> list:
    """The cache files of a scene's ``stage`` under ``root``: every camera's depth or class map, and for
    ``semantics`` the instance maps beside the class maps that exist or that ``record``'s entry of the stage
    lists (a segmenter without instances writes none; one the run wrote and that is gone is damage)."""
    frames = list(frames)
    if stage != 'semantics':
        return cache_files(frames, root, DEPTH_EXT)
    files = (((record or {}).get('stages') or {}).get(stage) or {}).get('files')
    known = files if isinstance(files, dict) else {}
    inst = [p for p in cache_files(frames, root, INSTANCE_EXT)
            if os.path.lexists(p) or os.path.relpath(p, root) in known]
    return cache_files(frames, root, SEMANTIC_EXT) + inst


def class_map_of(path: str) -> str | None:
    """The class map an instance map stands beside (the file that marks its image done), else None."""
    suffix = '.' + INSTANCE_EXT
    return path[:-len(suffix)] + '.' + SEMANTIC_EXT if path.endswith(suffix) else None


def damaged_caches(record: dict | None, stage: str, paths: Sequence[str], root: str, digests: bool = True) -> dict:
    """``{path: why}`` of the cache files of one scene's ``stage`` (``semantics`` or ``depth``) that a
    resume must not trust: missing, not whole (:func:`~shelfocc.fileio.integrity.intact`: cut short,
    empty, random bytes, a directory or link in its place) or, with ``digests`` and when the scene's
    status record keeps the size and CRC-32 of each file the stage wrote (``stages.<stage>.files``,
    by path relative to ``root``), different from them (bit flips included)."""
    files = (((record or {}).get('stages') or {}).get(stage) or {}).get('files') if digests else None
    if not isinstance(files, dict):
        files = None
    bad = {}
    for path in paths:
        why = intact(path, members=('depth',) if path.endswith('.' + DEPTH_EXT) else ())
        if not why and files is not None:
            want = files.get(os.path.relpath(path, root))
            if want is not None and want != file_digest(path):
                why = 'differs from the file the run wrote (size or CRC-32)'
        if why:
            bad[path] = why
    return bad


def labels_complete(record: dict | None, label_root: str, scene: str, tokens: Iterable[str], chash: str) -> bool:
    """Whether a scene's labels are complete: its status record says its ``labels`` stage finished
    under configuration ``chash`` and every keyframe's label file exists.

    When the record keeps each file's size and CRC-32 (``stages.labels.files``), every file must
    match them: a label file damaged after the run is not trusted. A record without ``stages``
    (written by the label runner before the runs were merged) counts by its ``state`` alone, so an
    existing output folder resumes.
    """
    if not record or record.get('state') != 'finished' or record.get('config_hash') != chash:
        return False
    stages = record.get('stages')
    entry = (stages or {}).get('labels') or {}
    if stages is not None and entry.get('state') not in DONE_STATES:
        return False
    files = entry.get('files')
    for t in tokens:
        path = label_path(label_root, scene, t)
        if not os.path.isfile(path):
            return False
        if files is not None and files.get(t) != file_digest(path):
            logger.warning('%s: differs from the file the run wrote (size or CRC-32); scene %s is done again',
                           path, scene)
            return False
    return True


def check_label_dir(cfg: PipelineConfig, chash: str) -> None:
    """Refuse a label folder holding labels of another configuration (unless ``overwrite``)."""
    meta_path = os.path.join(cfg.label_dir, 'meta.json')
    if cfg.overwrite or not os.path.lexists(meta_path):
        return
    check_file_entry(meta_path)
    meta = load_json(meta_path, 'label set meta.json')
    if not isinstance(meta, dict):
        raise InputError(f'{meta_path}: not a label set meta.json (a JSON {type(meta).__name__}, not an object); '
                         'pass --overwrite or choose another --out-dir')
    old = meta.get('config_hash')
    if old != chash:
        raise InputError(f'{cfg.label_dir} holds labels of another configuration (hash {old} != {chash}); '
                         'pass --overwrite or choose another --out-dir')


def check_semantic_class_list(semantic_root: str, engine: EngineConfig) -> None:
    """Refuse a GroundedSAM semantic cache whose vocabulary maps to another class list than the engine's
    ``target`` (its ``meta.json`` records ``class_list`` off the default, Occ3D-nuScenes): the ids of one
    list read as classes of another would be labelled without an error."""
    path = os.path.join(semantic_root, 'meta.json')
    if not os.path.isfile(path):
        return
    meta = load_json(path, 'semantic cache meta.json')
    if not isinstance(meta, dict) or meta.get('kind') != 'grounded_sam':
        return
    name = meta.get('class_list', 'occ3d-nuscenes')
    if name not in CLASS_SETS or CLASS_SETS[name].names != tuple(engine.target.class_names):
        raise InputError(f'{path}: the semantic cache holds {name} class ids, but the label engine is configured '
                         f'for the {engine.target.preset} class list (target.*); segment with a vocabulary of that '
                         'list or set the matching target.preset')


def build_plan(cfg: PipelineConfig, scenes: Sequence[str] | None = None) -> RunPlan:
    """Read and parse ``cfg.info_file`` once and find what is complete.

    Args:
        cfg: the run's settings.
        scenes: scene names to run (default: every scene of the info file).

    Raises:
        InputError: bad infos, unknown scene names, no frames, or (when labels are made) a label
            folder of another configuration.
    """
    engine = engine_config(cfg)
    chash = config_hash(engine)
    metainfo, infos = load_infos(cfg.info_file)
    frames = group_scenes(infos, cfg.data_root, engine.inputs.img_prefix, where=cfg.info_file,
                          scenes=None if scenes is None else list(scenes))
    if not frames:
        raise InputError(f'{cfg.info_file}: no frames to process')
    if 'labels' in cfg.stages:
        check_label_dir(cfg, chash)
        check_semantic_class_list(cfg.semantic_root, engine)
        logger.info('ShelfOcc %s label engine, config %s:\n%s', __version__, chash,
                    json.dumps(engine.to_dict(), indent=1, sort_keys=True))
    tokens: OrderedDict = OrderedDict()          # every scene of the file, for the output writer
    for info in infos:
        tokens.setdefault(info['scene_name'], []).append(str(info.get('token')))
    label_root = os.path.join(cfg.label_dir, LABELS_SUBDIR)
    complete, previous = {}, {}
    for scene, toks in tokens.items():
        record = read_status(cfg.work_dir, scene)
        done = set()
        if labels_complete(record, label_root, scene, toks, chash):
            done.add('labels')
        if scene in frames:
            previous[scene] = record
            for stage, root in (('semantics', cfg.semantic_root), ('depth', cfg.depth_root)):
                # the CRC-32 of every cache file is checked only where the scene's labels are still to
                # be made (then its caches are read anyway); else their structure alone
                if stage in cfg.stages:
                    bad = damaged_caches(record, stage, stage_cache_files(frames[scene], stage, root, record),
                                         root, digests='labels' not in done)
                    if not bad:
                        done.add(stage)
                    elif any(os.path.lexists(p) for p in bad):
                        logger.warning('scene %s: %d %s cache files not trusted (first: %s: %s); done again',
                                       scene, len(bad), stage, *next(iter(bad.items())))
        complete[scene] = frozenset(done)
    plan = RunPlan(cfg=cfg, engine=engine, config_hash=chash, metainfo=metainfo, infos=infos,
                   scene_names=list(tokens), frames=frames, complete=complete, previous=previous)
    logger.info('%d scenes: %d to do, %d already complete', len(frames), len(plan.todo()),
                len(frames) - len(plan.todo()))
    return plan
