import json

import pytest


@pytest.fixture(scope='session')
def tiny_models(tmp_path_factory):
    """Tiny random Grounding DINO / SAM / Depth Anything folders (built once per session)."""
    pytest.importorskip('transformers')
    from shelfocc.foundation.tiny import make_tiny_models
    return make_tiny_models(str(tmp_path_factory.mktemp('tiny_models')))


@pytest.fixture(scope='session')
def small_vocab(tmp_path_factory):
    path = tmp_path_factory.mktemp('vocab') / 'vocab.json'
    path.write_text(json.dumps({'background': ['sky'], 'classes': {
        'car': ['car'], 'traffic_cone': ['traffic-cone'], 'vegetation': ['tree']}}))
    return str(path)
