"""The paper's vocabulary data file and its validation."""
import json

import pytest

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.fileio import InputError
from shelfocc.foundation.vocabulary import load_vocabulary, vocabulary_from_dict

# Paper vocabulary, written out by hand from the paper's table (conventions.md section 4).
PAPER = {
    'barrier': 'barricade, barrier', 'bicycle': 'bicycle', 'bus': 'bus', 'car': 'car, sedan, van',
    'construction_vehicle': 'excavator, crane', 'motorcycle': 'motorcycle, scooter',
    'pedestrian': 'person, pedestrian', 'traffic_cone': 'traffic-cone', 'trailer': 'trailer',
    'truck': 'lorry, truck', 'driveable_surface': 'highway, street, roadmarking',
    'sidewalk': 'sidewalk, walkway', 'terrain': 'turf, grass, sand',
    'manmade': 'building, wall, fence, pole, sign, light, bridge, billboard',
    'vegetation': 'bush, plants, tree'}


def test_default_is_the_papers():
    v = load_vocabulary()
    expected = {p.strip(): CLASS_TO_ID[c] for c, ps in PAPER.items() for p in ps.split(',')}
    assert dict(zip(v.prompts, v.class_ids.tolist())) == expected
    assert v.background == ('sky',)
    assert v.class_of('van') == 4 and v.class_of('tree') == 16


@pytest.mark.parametrize('classes,match', [
    ({'car': ['car'], 'free': ['air']}, 'not an Occ3D semantic class'),
    ({'cars': ['car']}, 'not an Occ3D semantic class'),
    ({'car': ['car'], 'truck': ['car']}, 'already maps'),
    ({'car': ['sky']}, 'background'),
    ({'car': ['Car']}, 'lower-case'),
    ({'car': ['car . van']}, 'lower-case'),
    ({'car': []}, 'non-empty'),
])
def test_invalid(classes, match):
    with pytest.raises(InputError, match=match):
        vocabulary_from_dict({'classes': classes, 'background': ['sky']}, 'v.json')


def test_file_errors(tmp_path):
    with pytest.raises(InputError, match='not found'):
        load_vocabulary(str(tmp_path / 'nope.json'))
    bad = tmp_path / 'bad.json'
    bad.write_text('{oops')
    with pytest.raises(InputError, match='bad.json'):
        load_vocabulary(str(bad))
    good = tmp_path / 'v.json'
    good.write_text(json.dumps({'classes': {'car': ['car']}, 'background': ['sky']}))
    assert load_vocabulary(str(good)).prompts == ('car',)
