import os

import pytest

from tests._deps import require

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REALDATA = os.path.join(os.path.dirname(REPO), 'shared', 'realdata')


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
