"""End to end on the synthetic sequence: tiny random models, then the simulated-FM caches.

The labels of the tiny models are meaningless; what is checked is the plumbing (every stage
runs, caches and labels land where the engine contract says, status files, skipping, resume) and
that with the simulated caches the pipeline gives exactly what the label engine alone gives.
"""
import glob
import os
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.fileio import load_depth, load_labels, load_semantics
from shelfocc.runs import PipelineConfig, read_status, run_pipeline
from tests._deps import require

from .conftest import REPO, failing

INFO = 'infos/shelfocc_synthetic_infos.pkl'


def _labels(label_dir):
    out = {}
    for p in sorted(glob.glob(os.path.join(label_dir, 'gts', '*', '*', 'labels.npz'))):
        out[os.path.relpath(p, label_dir)] = load_labels(p)
    return out


def _assert_same(a, b):
    assert a and sorted(a) == sorted(b)
    for k in a:
        for key in ('semantics', 'mask_camera', 'mask_lidar'):
            np.testing.assert_array_equal(a[k][key], b[k][key], err_msg=f'{k} {key}')


def _tiny_cfg(synth_root, tiny_models, small_vocab, work, **kw):
    from shelfocc.foundation.grounded_sam import GroundedSAMConfig
    return PipelineConfig(
        data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(work),
        semantics=GroundedSAMConfig(grounding_dino=tiny_models['grounding_dino'], sam=tiny_models['sam'],
                                    vocabulary=small_vocab, device='cpu'),
        depth_model='depth-anything', depth_checkpoint=tiny_models['depth_anything'], device='cpu',
        progress=False, **kw)


def test_full_command_with_tiny_models(synth_root, tiny_models, small_vocab, tmp_path):
    work = tmp_path / 'run'
    env = dict(os.environ, HF_HUB_OFFLINE='1')
    cmd = [sys.executable, os.path.join(REPO, 'tools', 'run_pipeline.py'), '--data-root', synth_root,
           '--info-file', os.path.join(synth_root, INFO), '--work-dir', str(work),
           '--grounding-dino', tiny_models['grounding_dino'], '--sam', tiny_models['sam'],
           '--vocabulary', small_vocab, '--depth-model', 'depth-anything',
           '--depth-checkpoint', tiny_models['depth_anything'], '--device', 'cpu', '--quiet',
           '--scenes', 'synth-0000']
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert 'scenes finished: 1, failed: 0' in r.stdout
    imgs = sorted(glob.glob(os.path.join(synth_root, 'samples', '*', 'synth-0000_*.jpg')))
    assert len(imgs) == 6
    for img in imgs:
        rel = os.path.splitext(os.path.relpath(img, synth_root))[0]
        sem = load_semantics(os.path.join(work, 'cache', 'semantics', rel + '.png'))
        depth, _ = load_depth(os.path.join(work, 'cache', 'depth', rel + '.npz'))
        assert sem.shape == depth.shape == (60, 100)         # one resolution: half the 120x200 images
    labels = _labels(work / 'labels')
    assert len(labels) == 3
    st = read_status(str(work), 'synth-0000')
    assert st['state'] == 'finished'
    assert {k: v['state'] for k, v in st['stages'].items()} == \
        {'semantics': 'finished', 'depth': 'finished', 'labels': 'finished'}
    assert read_status(str(work), 'synth-0001') is None
    # second run (same settings, in-process): everything is complete and skipped, outputs unchanged
    cfg = _tiny_cfg(synth_root, tiny_models, small_vocab, work)
    assert run_pipeline(cfg, scenes=['synth-0000'])['finished'] == ['synth-0000']
    st = read_status(str(work), 'synth-0000')
    assert {v['state'] for v in st['stages'].values()} == {'skipped'}
    _assert_same(labels, _labels(work / 'labels'))


def test_sim_caches_match_engine_alone(synth_root, tmp_path):
    sem, dep = os.path.join(synth_root, 'semantics', 'sim'), os.path.join(synth_root, 'depth', 'sim')
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO),
                         work_dir=str(tmp_path / 'run'), semantic_root=sem, depth_root=dep, progress=False)
    summary = run_pipeline(cfg)          # caches complete: no model is ever built
    assert summary == {'finished': ['synth-0000', 'synth-0001'], 'failed': {}}
    st = read_status(cfg.work_dir, 'synth-0001')
    assert [st['stages'][s]['state'] for s in ('semantics', 'depth', 'labels')] == ['skipped', 'skipped', 'finished']
    ref = tmp_path / 'engine'
    r = subprocess.run([sys.executable, os.path.join(REPO, 'tools', 'create_shelfocc_labels.py'),
                        '--data-root', synth_root, '--info-file', os.path.join(synth_root, INFO),
                        '--depth-root', dep, '--semantic-root', sem, '--out-dir', str(ref), '--quiet'],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_same(_labels(cfg.label_dir), _labels(ref))
    assert os.path.isfile(os.path.join(cfg.label_dir, 'shelfocc_infos.pkl'))


def test_failure_leaves_no_partial_output_and_resumes(synth_root, tiny_models, small_vocab, tmp_path):
    cfg = _tiny_cfg(synth_root, tiny_models, small_vocab, tmp_path / 'run', max_retries=0)
    stages = failing('depth', {'synth-0000': 1})          # the depth stage fails on attempt 1
    summary = run_pipeline(cfg, scenes=['synth-0000'], stage_funcs=stages)
    assert 'injected failure' in summary['failed']['synth-0000'] and not summary['finished']
    st = read_status(cfg.work_dir, 'synth-0000')
    assert st['state'] == 'failed' and st['stages']['depth']['state'] == 'failed'
    assert 'Traceback' in st['stages']['depth']['traceback']
    assert st['stages']['semantics']['state'] == 'finished'
    files = [f for _, _, fs in os.walk(cfg.work_dir) for f in fs]
    assert not [f for f in files if f.endswith('.tmp')]
    assert not os.path.isdir(os.path.join(cfg.label_dir, 'gts', 'synth-0000'))
    assert not glob.glob(os.path.join(cfg.depth_root, '**', '*.npz'), recursive=True)
    # the next run (attempt 2 > 1 injected failure) resumes: semantics skipped, the rest done
    summary = run_pipeline(cfg, scenes=['synth-0000'], stage_funcs=stages)
    assert summary['finished'] == ['synth-0000']
    st = read_status(cfg.work_dir, 'synth-0000')
    assert st['attempt'] == 2 and st['stages']['semantics']['state'] == 'skipped'
    assert st['stages']['depth']['state'] == 'finished' and st['stages']['labels']['state'] == 'finished'


def test_local_retry(synth_root, tmp_path):
    sem, dep = os.path.join(synth_root, 'semantics', 'sim'), os.path.join(synth_root, 'depth', 'sim')
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(tmp_path),
                         semantic_root=sem, depth_root=dep, stages=('depth', 'labels'), max_retries=1,
                         progress=False)
    summary = run_pipeline(cfg, scenes=['synth-0001'], stage_funcs=failing('depth', {'synth-0001': 1}))
    assert summary == {'finished': ['synth-0001'], 'failed': {}}
    assert read_status(str(tmp_path), 'synth-0001')['attempt'] == 2


def test_stale_temporaries_of_a_killed_attempt_are_removed(synth_root, tmp_path):
    import shutil
    sem = tmp_path / 'sem'
    shutil.copytree(os.path.join(synth_root, 'semantics', 'sim'), sem)
    mine = sorted(glob.glob(str(sem / 'samples' / 'CAM_FRONT' / 'synth-0001__*.png')))[:2]
    other = glob.glob(str(sem / 'samples' / 'CAM_FRONT' / 'synth-0000__*.png'))[0]
    assert any(p.endswith('.inst.png') for p in mine)    # a class map's and its instance map's temporaries
    stale = [os.path.join(os.path.dirname(p), f'.{os.path.basename(p)}.abc123.tmp') for p in mine + [other]]
    for p in stale:
        open(p, 'wb').close()
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(tmp_path),
                         semantic_root=str(sem), depth_root=os.path.join(synth_root, 'depth', 'sim'),
                         stages=('semantics',), progress=False)
    run_pipeline(cfg, scenes=['synth-0001'])
    assert not any(os.path.exists(p) for p in stale[:2]) and os.path.exists(stale[2])   # only that scene's own


def test_ray_two_workers_retry(synth_root, tmp_path):
    require('ray')
    sem, dep = os.path.join(synth_root, 'semantics', 'sim'), os.path.join(synth_root, 'depth', 'sim')
    # synth-0000's worker process dies on the first attempt (as on a node failure): the actor is
    # replaced and the scene retried
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO),
                         work_dir=str(tmp_path / 'ray'), semantic_root=sem, depth_root=dep, max_retries=1,
                         progress=False)
    summary = run_pipeline(cfg, launcher='ray', num_workers=2,
                           stage_funcs=failing('depth', {'synth-0000': 1}, kind='exit'))
    assert sorted(summary['finished']) == ['synth-0000', 'synth-0001'] and summary['failed'] == {}
    st = read_status(cfg.work_dir, 'synth-0000')
    assert st['attempt'] == 2 and st['state'] == 'finished'
    assert read_status(cfg.work_dir, 'synth-0001')['attempt'] == 1
    local = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO),
                           work_dir=str(tmp_path / 'local'), semantic_root=sem, depth_root=dep, progress=False)
    run_pipeline(local)
    _assert_same(_labels(cfg.label_dir), _labels(local.label_dir))
    assert not [f for _, _, fs in os.walk(cfg.work_dir) for f in fs if f.endswith('.tmp')]


def test_bad_stage_name():
    with pytest.raises(ValueError, match='unknown stages'):
        PipelineConfig(data_root='.', info_file='x', work_dir='w', stages=('semantic',))
