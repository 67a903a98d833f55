import os

import pytest

from tests._deps import require

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REALDATA = os.path.join(os.path.dirname(REPO), 'shared', 'realdata')
PKG = os.path.join(REPO, 'projects', 'ShelfOcc', 'shelfocc')


RAYCAST = os.path.join(PKG, 'core', 'raycast')
TESTS = os.path.join(REPO, 'tests')


def _newest_source(folder: str) -> float:
    return max((os.path.getmtime(os.path.join(folder, f)) for f in os.listdir(folder) if f.endswith('.py')),
               default=0.0)


def _drop_stale_numba_caches(roots: tuple = (PKG, TESTS)) -> None:
    """Delete numba's on-disk kernels older than their folder's sources or the ray kernels' sources.

    numba keys a cached kernel on its own source file only, so a kernel that inlines a routine of
    another module (``core/raycast/walk.py``'s stepping routine, which the other ray kernels and the
    reference kernels of ``tests/core/test_raycast.py`` inline) would run stale code after that module
    is edited. Tests must run what the tree says: such caches are dropped before the session imports
    the package.
    """
    raycast = _newest_source(RAYCAST)
    for root in roots:
        for d, dirs, _files in os.walk(root):
            dirs[:] = [x for x in dirs if x != '__pycache__']
            cache = os.path.join(d, '__pycache__')
            if not os.path.isdir(cache):
                continue
            newest = max(_newest_source(d), raycast)
            for f in os.listdir(cache):
                path = os.path.join(cache, f)
                if f.endswith(('.nbi', '.nbc')) and os.path.getmtime(path) < newest:
                    os.remove(path)


_drop_stale_numba_caches()


@pytest.fixture(scope='session')
def realdata():
    """Path of ../shared/realdata (real nuScenes samples); skips the test when absent."""
    if not os.path.isdir(REALDATA):
        pytest.skip('../shared/realdata is not present')
    return REALDATA


@pytest.fixture(scope='session')
def tiny_models(tmp_path_factory):
    """Tiny random Grounding DINO / SAM / Depth Anything folders, built once per test session."""
    require('transformers')
    from shelfocc.foundation.tiny import make_tiny_models
    return make_tiny_models(str(tmp_path_factory.mktemp('tiny_models')))
