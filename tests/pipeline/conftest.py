import json
import os
import subprocess
import sys

import pytest

from shelfocc.runs import STAGE_FUNCS, read_status

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope='session')
def synth_root(tmp_path_factory):
    """The embedded synthetic sequence (tiny config: 2 scenes x 3 keyframes x 2 cameras)."""
    tool = os.path.join(REPO, 'tools', 'make_synthetic.py')
    out = str(tmp_path_factory.mktemp('synth'))
    subprocess.run([sys.executable, tool, '--out-dir', out, '--config',
                    os.path.join(REPO, 'configs', 'synthetic', 'tiny.py'), '--scenes', '2', '--quiet'],
                   check=True, capture_output=True)
    return out


@pytest.fixture(scope='session')
def small_vocab(tmp_path_factory):
    path = tmp_path_factory.mktemp('vocab') / 'vocab.json'
    path.write_text(json.dumps({'background': ['sky'], 'classes': {
        'car': ['car'], 'driveable_surface': ['street'], 'vegetation': ['tree']}}))
    return str(path)


class FailFirstAttempts:
    """A stage that fails the first ``n`` attempts at each scene of ``scenes = {scene: n}``, then runs
    the real stage ``stage``: the test aid for retries and the no-half-written-output guarantee.

    Attempts are read from the scene's status record (written before any stage runs), so they are
    counted across runs and across worker processes. ``kind``: ``raise`` (an exception) or ``exit``
    (the worker process dies, as on a node failure; Ray launcher only). Picklable, so it reaches
    Ray actors.
    """

    def __init__(self, stage: str, scenes: dict, kind: str = 'raise'):
        self.stage, self.scenes, self.kind = stage, dict(scenes), kind

    def __call__(self, plan, scene, models):
        attempt = read_status(plan.cfg.work_dir, scene)['attempt']
        if attempt <= self.scenes.get(scene, 0):
            if self.kind == 'exit':
                os._exit(17)
            raise RuntimeError(f'scene {scene}: injected failure (attempt {attempt})')
        return STAGE_FUNCS[self.stage](plan, scene, models)


def failing(stage: str, scenes: dict, kind: str = 'raise') -> dict:
    """The standard stages with ``stage`` replaced by a :class:`FailFirstAttempts` wrapper."""
    return dict(STAGE_FUNCS, **{stage: FailFirstAttempts(stage, scenes, kind)})
