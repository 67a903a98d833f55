"""The one status record of a scene: ``<work_dir>/status/<scene>.json``.

A run of the label tool alone uses its output folder as ``work_dir``. Layout::

    scene          the scene name
    state          running | finished | failed
    attempt        1 on the first run of the scene, +1 on every later run or retry
    config_hash    hash of the label engine configuration (see :func:`config_hash`)
    frames         keyframes of the scene
    stages         {stage: {state: running|finished|skipped|failed, seconds, counts..., error, traceback}}
                   for the stages of this attempt (they run in the order of STAGES)
    frame_stats    {token: per-frame statistics of the label engine} (kept when labels are skipped)
    error          '<stage>: <message>' of a failed attempt
    traceback      its Python traceback
    host, pid      where the attempt ran
    started, updated   ISO times

Every save is atomic (:func:`shelfocc.fileio.write_json`), so a reader never sees a half-written
record; a killed attempt leaves ``state: running``, which the next attempt replaces.
"""
from __future__ import annotations

import datetime
import json
import os
import socket
from typing import Any

from shelfocc.fileio import write_json

STATUS_SUBDIR = 'status'


def status_path(work_dir: str, scene: str) -> str:
    """``<work_dir>/status/<scene>.json``."""
    return os.path.join(work_dir, STATUS_SUBDIR, f'{scene}.json')


def read_status(work_dir: str, scene: str) -> dict | None:
    """The status record of ``scene``; None when there is none, or it cannot be read or is not a JSON
    object (a damaged record is never trusted: the scene is done again)."""
    path = status_path(work_dir, scene)
    if not os.path.isfile(path):
        return None
    try:
        with open(path) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None   # a damaged record is not trusted


def _now() -> str:
    return datetime.datetime.now().isoformat(timespec='seconds')


class SceneStatus:
    """The status record of one attempt at one scene, saved on every change.

    Args:
        work_dir: run folder (the record goes to :func:`status_path`).
        scene: scene name.
        config_hash: label engine configuration hash of the run.
        frames: keyframes of the scene.
    """

    def __init__(self, work_dir: str, scene: str, config_hash: str, frames: int):
        self.work_dir = work_dir
        old = read_status(work_dir, scene) or {}
        self.data = dict(scene=scene, state='running', attempt=int(old.get('attempt', 0)) + 1,
                         config_hash=config_hash, frames=int(frames), stages={},
                         frame_stats={}, host=socket.gethostname(), pid=os.getpid(),
                         started=_now())
        self.save()

    @property
    def attempt(self) -> int:
        """This attempt's number (1 for the first)."""
        return self.data['attempt']

    def stage(self, name: str, state: str, **extra: Any) -> None:
        """Set the entry of stage ``name`` (replacing the previous one) and save."""
        self.data['stages'][name] = dict(state=state, **extra)
        self.save()

    def finish(self, state: str, **extra: Any) -> None:
        """Set the scene's final ``state`` (``finished`` or ``failed``, with ``error``...) and save."""
        self.data.update(state=state, **extra)
        self.save()

    def save(self) -> None:
        """Write the record atomically."""
        self.data['updated'] = _now()
        write_json(status_path(self.work_dir, self.data['scene']), self.data)
