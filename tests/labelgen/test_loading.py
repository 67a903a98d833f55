"""The engine's threaded view loading and background label writing against their serial counterparts."""
import dataclasses
import os

import numpy as np
import pytest

from shelfocc.fileio import InputError, load_labels
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen import loading as loading_mod
from shelfocc.labelgen.config import build_config
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.runs import label_file
from shelfocc.runs import labels as run_labels_mod

from . import toy_scene as ts

N_FRAMES = 5


@pytest.fixture()
def scene(tmp_path):
    root = str(tmp_path / 'in')
    info = ts.make_scene(root, n_frames=N_FRAMES, with_car=True)
    _, infos = load_infos(info)
    frames = group_scenes(infos, root)['toy']
    return root, frames


def _labeler(root, overrides=None):
    return SceneLabeler(build_config(None, overrides or {}), os.path.join(root, 'depth'), os.path.join(root, 'sem'))


def _same_view(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x is not None and y is not None and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


def test_threaded_loading_gives_the_serial_views_in_order(scene):
    root, frames = scene
    lab = _labeler(root, {'motion': {'enabled': True}})
    serial = [[lab.load_view(f, c) for c in f.cameras] for f in frames]
    seen = []
    views = loading_mod.load_views(lab.load_view, frames, seen.append, workers=3)  # a pool even on a small machine
    assert seen == [1] * N_FRAMES
    assert [len(v) for v in views] == [len(f.cameras) for f in frames]
    for fa, fb in zip(views, serial):
        for a, b in zip(fa, fb):
            _same_view(a, b)


def test_a_bad_file_in_a_later_frame_is_named(scene):
    root, frames = scene
    cam = frames[3].cameras[1]
    path = cam.cache_path(os.path.join(root, 'depth'), '.npz')
    with open(path, 'wb') as f:
        f.write(b'not a depth file')
    with pytest.raises(InputError, match=os.path.basename(path)):
        loading_mod.load_views(_labeler(root).load_view, frames, workers=3)


def test_background_writes_are_the_engine_labels_and_an_error_stops_the_scene(scene, tmp_path, monkeypatch):
    root, frames = scene
    cfg = build_config()
    out = str(tmp_path / 'out')
    run_labels_mod.label_scene(cfg, os.path.join(root, 'depth'), os.path.join(root, 'sem'), out, 'toy', frames)
    direct = list(_labeler(root).label_scene(frames))
    for frame, labels, _ in direct:
        got = load_labels(label_file(out, 'toy', frame.token))
        for k, v in labels.items():
            assert np.array_equal(got[k], v), (frame.token, k)
    # a write that fails (a full disk) raises from label_scene; the files of the other frames are whole
    real = run_labels_mod.save_labels
    calls = []

    def failing(path, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, 'No space left on device', path)
        real(path, **kw)

    monkeypatch.setattr(run_labels_mod, 'save_labels', failing)
    out2 = str(tmp_path / 'out2')
    with pytest.raises(OSError, match='No space left'):
        run_labels_mod.label_scene(cfg, os.path.join(root, 'depth'), os.path.join(root, 'sem'), out2, 'toy', frames)
    first = label_file(out2, 'toy', frames[0].token)
    assert np.array_equal(load_labels(first)['semantics'], direct[0][1]['semantics'])
    assert not os.path.exists(label_file(out2, 'toy', frames[1].token))
