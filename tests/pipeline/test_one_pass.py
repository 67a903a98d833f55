"""Orchestration in one pass: the info file is read and parsed once per run, every scene has one
status record in one layout, and the label set's infos and meta are written once at the end.

Both entry points are checked: the pipeline (``run_pipeline``, here on the simulated caches, so
no model is built) and the label tool's ``run_labels``.
"""
import builtins
import glob
import json
import os
import pickle

import pytest

import shelfocc.fileio.infos as infos_mod
import shelfocc.runs.runner as runs_runner
from shelfocc.labelgen.config import build_config
from shelfocc.runs import PipelineConfig, read_status, run_labels, run_pipeline

from .conftest import failing

INFO = 'infos/shelfocc_synthetic_infos.pkl'
SCENES = ['synth-0000', 'synth-0001']

#: The one layout of a status record (``shelfocc.runs.status``); a failed attempt adds the error.
LAYOUT = {'scene', 'state', 'attempt', 'config_hash', 'frames', 'stages', 'frame_stats', 'host', 'pid',
          'started', 'updated'}
FAILED = LAYOUT | {'error', 'traceback'}


def _cfg(synth_root, work, **kw):
    return PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(work),
                          semantic_root=os.path.join(synth_root, 'semantics', 'sim'),
                          depth_root=os.path.join(synth_root, 'depth', 'sim'), progress=False, **kw)


def _labels_only(synth_root, out, **kw):
    return run_labels(synth_root, os.path.join(synth_root, INFO), os.path.join(synth_root, 'depth', 'sim'),
                      os.path.join(synth_root, 'semantics', 'sim'), str(out), build_config(), progress=False, **kw)


@pytest.fixture
def counted(monkeypatch, synth_root):
    """Counts of info-file opens, frame parses and output-writer calls."""
    info = os.path.abspath(os.path.join(synth_root, INFO))
    counts = {'open': 0, 'parse': 0, 'write': []}
    real_open, real_parse, real_write = builtins.open, infos_mod.parse_frame, runs_runner.write_outputs

    def open_(file, *a, **k):
        if isinstance(file, (str, os.PathLike)) and os.path.abspath(file) == info:
            counts['open'] += 1
        return real_open(file, *a, **k)

    def parse(*a, **k):
        counts['parse'] += 1
        return real_parse(*a, **k)

    def write(plan, finished, **kw):
        counts['write'].append(sorted(finished))
        return real_write(plan, finished, **kw)

    monkeypatch.setattr(builtins, 'open', open_)
    monkeypatch.setattr(infos_mod, 'parse_frame', parse)
    monkeypatch.setattr(runs_runner, 'write_outputs', write)
    return counts


def _frames(synth_root):
    with open(os.path.join(synth_root, INFO), 'rb') as f:
        return len(pickle.load(f)['data_list'])


@pytest.mark.parametrize('entry', ['pipeline', 'labels'])
def test_info_read_once_parsed_once_written_once(synth_root, tmp_path, counted, entry):
    n_frames = _frames(synth_root)
    counted['open'] = 0
    if entry == 'pipeline':
        summary = run_pipeline(_cfg(synth_root, tmp_path))
        assert summary == {'finished': SCENES, 'failed': {}}
    else:
        summary = _labels_only(synth_root, tmp_path)
        assert summary == {'finished': SCENES, 'skipped': [], 'failed': {}}
    assert counted['open'] == 1                          # one read of the info file for the whole run
    assert counted['parse'] == n_frames                  # every frame parsed once, for every stage
    assert counted['write'] == [SCENES]                  # infos + meta written once, at the end
    infos = pickle.load(open(tmp_path / ('labels' if entry == 'pipeline' else '') / 'shelfocc_infos.pkl', 'rb'))
    assert len(infos['data_list']) == n_frames
    # a second run: everything complete, still one read, one parse per frame, one write
    counted.update(open=0, parse=0, write=[])
    if entry == 'pipeline':
        assert run_pipeline(_cfg(synth_root, tmp_path))['finished'] == SCENES
    else:
        assert _labels_only(synth_root, tmp_path)['skipped'] == SCENES
    assert counted['open'] == 1 and counted['parse'] == n_frames and counted['write'] == [SCENES]


def test_no_writer_without_the_labels_stage(synth_root, tmp_path, counted):
    run_pipeline(_cfg(synth_root, tmp_path, stages=('semantics', 'depth')))
    assert counted['write'] == [] and counted['open'] == 1
    assert not os.path.exists(tmp_path / 'labels' / 'shelfocc_infos.pkl')


def _status_files(root):
    return sorted(os.path.relpath(p, root) for p in glob.glob(os.path.join(root, '**', 'status', '*'),
                                                              recursive=True))


def test_one_status_record_per_scene_in_one_layout(synth_root, tmp_path):
    work = tmp_path / 'run'
    with open(os.path.join(synth_root, INFO), 'rb') as f:
        data_list = pickle.load(f)['data_list']
    tokens = {s: sorted(str(i['token']) for i in data_list if i['scene_name'] == s) for s in SCENES}
    run_pipeline(_cfg(synth_root, work))
    assert _status_files(work) == [f'status/{s}.json' for s in SCENES]       # none under labels/
    meta = json.load(open(work / 'labels' / 'meta.json'))
    for scene in SCENES:
        st = read_status(str(work), scene)
        assert set(st) == LAYOUT, set(st) ^ LAYOUT
        assert st['scene'] == scene and st['state'] == 'finished' and st['attempt'] == 1
        assert st['config_hash'] == meta['config_hash'] and st['frames'] == 3
        assert {k: e['state'] for k, e in st['stages'].items()} == \
            {'semantics': 'skipped', 'depth': 'skipped', 'labels': 'finished'}
        assert all('seconds' in e for e in st['stages'].values())
        assert sorted(st['frame_stats']) == tokens[scene]
    stats = read_status(str(work), SCENES[0])['frame_stats']
    run_pipeline(_cfg(synth_root, work))                   # complete: skipped, frame stats kept
    st = read_status(str(work), SCENES[0])
    assert set(st) == LAYOUT and st['attempt'] == 2 and st['frame_stats'] == stats
    assert {e['state'] for e in st['stages'].values()} == {'skipped'}

    # the label tool: the same record, in its output folder
    out = tmp_path / 'labels_only'
    _labels_only(synth_root, out)
    assert _status_files(out) == [f'status/{s}.json' for s in SCENES]
    for scene in SCENES:
        st = read_status(str(out), scene)
        assert set(st) == LAYOUT and set(st['stages']) == {'labels'} and st['state'] == 'finished'
        assert st['config_hash'] == meta['config_hash']


def test_failed_record_layout_and_the_run_goes_on(synth_root, tmp_path):
    cfg = _cfg(synth_root, tmp_path, stages=('depth', 'labels'), max_retries=0)
    summary = run_pipeline(cfg, stage_funcs=failing('labels', {'synth-0000': 1}))
    assert summary['finished'] == ['synth-0001'] and 'injected failure' in summary['failed']['synth-0000']
    st = read_status(cfg.work_dir, 'synth-0000')
    assert set(st) == FAILED, set(st) ^ FAILED
    assert st['state'] == 'failed' and st['error'].startswith('labels: ') and 'Traceback' in st['traceback']
    assert st['stages']['depth']['state'] == 'skipped'
    assert st['stages']['labels']['state'] == 'failed' and 'Traceback' in st['stages']['labels']['traceback']
    assert set(read_status(cfg.work_dir, 'synth-0001')) == LAYOUT
    infos = pickle.load(open(os.path.join(cfg.label_dir, 'shelfocc_infos.pkl'), 'rb'))['data_list']
    assert {i['scene_name'] for i in infos} == {'synth-0001'}
    # the next run redoes only the failed scene; the writer then offers both
    summary = run_pipeline(cfg, stage_funcs=failing('labels', {'synth-0000': 1}))
    assert summary == {'finished': SCENES, 'failed': {}}
    assert read_status(cfg.work_dir, 'synth-0001')['stages']['labels']['state'] == 'skipped'
    assert json.load(open(os.path.join(cfg.label_dir, 'meta.json')))['scenes_finished'] == SCENES


def test_estimate_quality_is_recorded_in_meta(synth_root, tmp_path, counted):
    """Opt-in: the label run records the GT-free estimate of the set and of each scene in meta.json,
    on the plan's frames (the info file is still read once); off by default, meta.json has no such entry."""
    out = tmp_path / 'labels'
    counted['open'] = 0
    _labels_only(synth_root, out, scenes=SCENES[:1], estimate_quality=True)
    assert counted['open'] == 1
    with open(out / 'meta.json') as f:
        meta = json.load(f)
    q = meta['label_quality']
    assert 0.0 <= q['score'] <= 1.0 and set(q['scenes']) == {SCENES[0]}
    assert q['scenes'][SCENES[0]]['frames_scored'] > 0
    plain = tmp_path / 'plain'
    _labels_only(synth_root, plain, scenes=SCENES[:1])
    with open(plain / 'meta.json') as f:
        assert 'label_quality' not in json.load(f)
