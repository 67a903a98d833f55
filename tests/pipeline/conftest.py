import json
import os
import subprocess
import sys

import pytest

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
