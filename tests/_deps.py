"""Optional test dependencies: a skip on a developer machine, a failure in CI.

``require('mmdet3d')`` imports and returns the module. When it cannot be imported:

* outside CI it skips (``pytest.importorskip``), with the reason and the install command;
* with ``CI`` set to a true value (``true``, ``1``, ``yes``; CI services set ``CI=true``) it fails:
  ``make test`` installs every test dependency, so a missing one there is a broken setup that a
  skip would hide (a suite of skipped mm tests "passes").

Only dependencies go through this; missing *data* (``../shared/realdata``) still skips everywhere.
"""
from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

#: Module -> what installs it (the extras of ``setup.py``; ``make test`` installs them all).
INSTALL = {
    'mmdet3d': 'pip install -e .[mm] (tools/install_mmcv.sh for mmcv)',
    'mmengine': 'pip install -e .[mm]',
    'torch': 'pip install torch (or -e .[mm])',
    'transformers': 'pip install -e .[labelgen]',
    'ray': 'pip install -e .[labelgen]',
    'nuscenes': 'pip install -e .[labelgen] (nuscenes-devkit)',
    'pyquaternion': 'pip install -e .[labelgen] (nuscenes-devkit brings it)',
    'pyoctomap': 'pip install -e .[tests]',
    'open3d': 'pip install open3d',
}


def in_ci() -> bool:
    """Whether the ``CI`` environment variable is set to a true value."""
    return os.environ.get('CI', '').strip().lower() in ('1', 'true', 'yes')


def require(module: str, reason: str | None = None) -> ModuleType:
    """Import ``module``; skip the test when it is missing, or fail when running in CI."""
    how = INSTALL.get(module.split('.')[0], 'make setup-full')
    why = reason or f'{module} is not installed ({how})'
    if not in_ci():
        return pytest.importorskip(module, reason=why)
    try:
        return importlib.import_module(module)
    except ImportError as e:
        pytest.fail(f'CI=true: {why}; a missing test dependency fails in CI instead of skipping '
                    f'({type(e).__name__}: {e})', pytrace=False)
