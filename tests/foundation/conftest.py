import json

import pytest


@pytest.fixture(scope='session')
def small_vocab(tmp_path_factory):
    path = tmp_path_factory.mktemp('vocab') / 'vocab.json'
    path.write_text(json.dumps({'background': ['sky'], 'classes': {
        'car': ['car'], 'traffic_cone': ['traffic-cone'], 'vegetation': ['tree']}}))
    return str(path)
