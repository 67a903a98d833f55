"""Scene sequences: grouping by scene in first-seen order, stable time order within a scene."""
from operator import attrgetter
from types import SimpleNamespace

from shelfocc.core.sequences import group_by_scene


def test_group_by_scene_hand_made():
    infos = [dict(token='b2', scene_name='b', timestamp=20), dict(token='a1', scene_name='a', timestamp=1),
             dict(token='b1', scene_name='b', timestamp=10), dict(token='a0', scene_name='a', timestamp=0),
             dict(token='a1bis', scene_name='a', timestamp=1)]
    out = group_by_scene(infos)
    assert list(out) == ['b', 'a']                                   # first-seen scene order
    assert [f['token'] for f in out['b']] == ['b1', 'b2']
    assert [f['token'] for f in out['a']] == ['a0', 'a1', 'a1bis']    # ties keep the input order
    assert [f['token'] for f in group_by_scene(infos, time=None)['a']] == ['a1', 'a0', 'a1bis']
    assert group_by_scene([]) == {}


def test_group_by_scene_custom_keys():
    frames = [SimpleNamespace(scene='x', t=3, n=0), SimpleNamespace(scene='y', t=1, n=1),
              SimpleNamespace(scene='x', t=2, n=2)]
    out = group_by_scene(frames, scene=attrgetter('scene'), time=attrgetter('t'))
    assert {k: [f.n for f in v] for k, v in out.items()} == {'x': [2, 0], 'y': [1]}
