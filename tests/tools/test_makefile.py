"""The Makefile's set-up: Python 3.10+ enforced, the pip steps skipped by their stamps when nothing
changed, redone when an input changes, and the install order that keeps one OpenCV."""
import glob
import os
import re
import shutil
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
INPUTS = ['Makefile', 'setup.py', 'tools/install_mmcv.sh'] + [
    os.path.relpath(p, REPO) for p in glob.glob(os.path.join(REPO, 'requirements', '*.txt'))]

pytestmark = pytest.mark.skipif(shutil.which('make') is None, reason='needs make')


def _copy(tmp_path):
    for rel in INPUTS:
        os.makedirs(os.path.dirname(tmp_path / rel) or tmp_path, exist_ok=True)
        shutil.copy2(os.path.join(REPO, rel), tmp_path / rel)
    return tmp_path


def _dry(cwd, target):
    res = subprocess.run(['make', '-n', target, f'PYTHON={sys.executable}'], cwd=cwd, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _stamp(cwd, text, name):
    m = re.search(r'touch (\.make/\w+/' + name + ')', text)
    assert m, text
    os.makedirs(os.path.dirname(cwd / m.group(1)), exist_ok=True)
    (cwd / m.group(1)).touch()
    return cwd / m.group(1)


def test_second_setup_skips_pip_until_an_input_changes(tmp_path):
    cwd = _copy(tmp_path)
    first = _dry(cwd, 'setup-full')
    assert first.count('-m pip install') >= 4
    # the install order: dependencies, then the stack without them, then the extras
    order = [first.index(s) for s in ('-r requirements/mm-deps.txt', '--no-deps -r requirements/mm-nodeps.txt',
                                      '-e ".[tests,labelgen]"')]
    assert order == sorted(order)
    assert all('-c requirements/constraints.txt' in ln for ln in first.splitlines() if '-m pip install' in ln)
    light, full = _stamp(cwd, first, 'light'), _stamp(cwd, first, 'full')
    again = _dry(cwd, 'setup-full')
    assert '-m pip install' not in again                      # nothing changed: no pip resolution
    # an input newer than the stamps: that step (and what depends on it) runs again
    t = os.path.getmtime(full) + 10
    os.utime(cwd / 'requirements' / 'mm-deps.txt', (t, t))
    redo = _dry(cwd, 'setup-full')
    assert '-r requirements/mm-deps.txt' in redo
    assert not re.search(r'-e \.$', redo, re.M) and light.is_file()      # the light step stays done


def test_constraints_keep_numpy_below_2_and_headless_opencv():
    text = open(os.path.join(REPO, 'requirements', 'constraints.txt')).read()
    assert re.search(r'^numpy[^#\n]*<2', text, re.M)
    deps = open(os.path.join(REPO, 'requirements', 'mm-deps.txt')).read()
    assert not re.search(r'^opencv-python\b(?!-headless)', deps, re.M)
    nodeps = open(os.path.join(REPO, 'requirements', 'mm-nodeps.txt')).read()
    assert {'mmengine', 'mmdet', 'mmdet3d', 'lyft-dataset-sdk'} <= set(re.findall(r'^([\w-]+)==', nodeps, re.M))


def test_python_39_is_refused():
    old = sorted(glob.glob(os.path.expanduser('~/.pyenv/versions/3.9*/bin/python')))
    if not old:
        pytest.skip('no Python 3.9 interpreter here')
    res = subprocess.run(['make', 'check-python', f'PYTHON={old[0]}'], cwd=REPO, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode != 0 and 'needs Python 3.10 or newer' in res.stderr
    ok = subprocess.run(['make', 'check-python', f'PYTHON={sys.executable}'], cwd=REPO, capture_output=True,
                        text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    setup = open(os.path.join(REPO, 'setup.py')).read()
    assert "python_requires='>=3.10'" in setup
