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
    ({'car': ['car'], 'free': ['air']}, 'not a semantic class of the occ3d-nuscenes'),
    ({'cars': ['car']}, 'not a semantic class of the occ3d-nuscenes'),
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


def test_waymo_vocabulary_maps_to_its_class_list():
    from shelfocc.core.classes import OCC3D_NUSCENES, OCC3D_WAYMO
    from shelfocc.synthetic.relabel import NUSCENES_TO_WAYMO
    w = load_vocabulary(class_set=OCC3D_WAYMO)
    assert w.class_list == 'occ3d-waymo' and w.background == ('sky',)
    assert set(w.class_ids.tolist()) == set(OCC3D_WAYMO.semantic_ids)   # every class has a prompt
    # a prompt of both vocabularies names the class the nuScenes-to-Waymo table sends its nuScenes class to,
    # where that class is one the table keeps whole (manmade's 'pole', 'sign', 'light' split in Waymo)
    paper = load_vocabulary()
    for p in set(paper.prompts) & set(w.prompts):
        src = OCC3D_NUSCENES.names[paper.class_of(p)]
        if src != 'manmade':
            assert OCC3D_WAYMO.names[w.class_of(p)] == NUSCENES_TO_WAYMO[src], p
    with pytest.raises(InputError, match='occ3d-waymo class list, but the labels are configured for occ3d-nuscenes'):
        load_vocabulary(w.source, class_set=OCC3D_NUSCENES)
    with pytest.raises(InputError, match='not a semantic class of the occ3d-waymo class list'):
        vocabulary_from_dict({'class_list': 'occ3d-waymo', 'classes': {'car': ['car']}}, 'v.json')
    with pytest.raises(InputError, match='not a class-list preset'):
        vocabulary_from_dict({'class_list': 'kitti', 'classes': {'car': ['car']}}, 'v.json')
