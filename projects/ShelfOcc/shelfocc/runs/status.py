"""Per-scene status files of a pipeline run: ``<work_dir>/status/<scene>.json``.

Content: ``{'scene', 'state': running|finished|failed, 'attempt', 'stages': {stage: {'state':
finished|skipped|failed|running, 'seconds', 'counts', 'error', 'traceback'}}, 'host', 'updated'}``.
Written atomically, so a reader never sees a half-written file.
"""
from __future__ import annotations

import datetime
import json
import os
import socket

from shelfocc.fileio import write_json


def status_path(work_dir: str, scene: str) -> str:
    return os.path.join(work_dir, 'status', f'{scene}.json')


def read_status(work_dir: str, scene: str) -> dict | None:
    path = status_path(work_dir, scene)
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        return json.load(f)


class SceneStatus:
    """Mutable status of one scene, saved on every change."""

    def __init__(self, work_dir: str, scene: str):
        self.work_dir = work_dir
        old = read_status(work_dir, scene) or {}
        self.data = dict(scene=scene, state='running', attempt=int(old.get('attempt', 0)) + 1,
                         stages={}, host=socket.gethostname(), pid=os.getpid())
        self.save()

    @property
    def attempt(self) -> int:
        return self.data['attempt']

    def stage(self, name: str, state: str, **extra) -> None:
        self.data['stages'][name] = dict(state=state, **extra)
        self.save()

    def finish(self, state: str, **extra) -> None:
        self.data.update(state=state, **extra)
        self.save()

    def save(self) -> None:
        self.data['updated'] = datetime.datetime.now().isoformat(timespec='seconds')
        write_json(status_path(self.work_dir, self.data['scene']), self.data)
