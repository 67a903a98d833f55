"""Runner: an interrupted run leaves no half-written file and resumes where it stopped."""
import json
import os

import pytest

import shelfocc.runs.labels as label_step
from shelfocc.fileio import atomic_path
from shelfocc.labelgen.config import build_config
from shelfocc.runs import label_file, run_labels

from . import toy_scene as ts


def test_interrupted_run_resumes(tmp_path, monkeypatch):
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=3)
    out = str(tmp_path / 'out')
    args = (str(tmp_path / 'in'), info, str(tmp_path / 'in' / 'depth'), str(tmp_path / 'in' / 'sem'), out,
            build_config())
    real = label_step.save_labels      # the one label-one-scene step writes through it
    calls = []

    def dying_save(path, **labels):
        calls.append(path)
        if len(calls) == 2:  # killed while writing the second frame: the bytes never reach the name
            with atomic_path(path) as f:
                f.write(b'partial')
                raise KeyboardInterrupt
        real(path, **labels)

    monkeypatch.setattr(label_step, 'save_labels', dying_save)
    with pytest.raises(KeyboardInterrupt):
        run_labels(*args, progress=False)
    st = json.load(open(os.path.join(out, 'status', 'toy.json')))
    assert st['state'] == 'running'
    assert os.path.isfile(label_file(out, 'toy', 'toy-000'))
    assert not os.path.exists(label_file(out, 'toy', 'toy-001'))
    assert not [f for _, _, fs in os.walk(out) for f in fs if f.endswith('.tmp')]
    monkeypatch.setattr(label_step, 'save_labels', real)
    summary = run_labels(*args, progress=False)
    assert summary['finished'] == ['toy']
    assert all(os.path.isfile(label_file(out, 'toy', f'toy-{i:03d}')) for i in range(3))
    assert run_labels(*args, progress=False)['skipped'] == ['toy']
