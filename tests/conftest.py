import os

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REALDATA = os.path.join(os.path.dirname(REPO), 'shared', 'realdata')


@pytest.fixture(scope='session')
def realdata():
    """Path of ../shared/realdata (real nuScenes samples); skips the test when absent."""
    if not os.path.isdir(REALDATA):
        pytest.skip('../shared/realdata is not present')
    return REALDATA
