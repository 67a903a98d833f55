"""The engine on the embedded synthetic sequence (a small one): quality floors against its GT.

8 frames, 3 cameras, 225x400 maps. The floors sit well below what the engine reaches, so they
catch a broken stage (wrong frames, a filter that erases the ground, a visibility mask that misses
the road), not tuning noise; measured on the simulated foundation model: full 35.9 mIoU15 / 45.5
IoU, no confidence filter 35.0 / 36.2, naive baseline 31.6 / 41.8.
"""
import os

import pytest

from shelfocc.labelgen.ablations import VARIANTS
from shelfocc.labelgen.config import build_config
from shelfocc.runs import run_labels
from shelfocc.scoring import evaluate_label_dirs
from shelfocc.synthetic import generate, load_config

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope='module')
def synth_root(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synth'))
    cfg = load_config(os.path.join(REPO, 'configs', 'synthetic', 'tiny.py'), num_frames=8,
                      cameras=('CAM_FRONT', 'CAM_BACK', 'CAM_FRONT_LEFT'), map_hw=(225, 400), image_hw=(225, 400))
    generate(cfg, root, progress=False)
    return root


def _score(root, out, src, variant='full'):
    info = os.path.join(root, 'infos', 'shelfocc_synthetic_infos.pkl')
    summary = run_labels(root, info, os.path.join(root, 'depth', src), os.path.join(root, 'semantics', src), out,
                         build_config(None, VARIANTS[variant][1]), progress=False)
    assert not summary['failed']
    return evaluate_label_dirs(os.path.join(out, 'gts'), os.path.join(root, 'gts'), progress=False)['occ3d']


def test_perfect_caches_reach_the_floor(synth_root, tmp_path):
    s = _score(synth_root, str(tmp_path / 'gt'), 'gt')
    assert s['miou_15'] > 0.45 and s['geo_iou'] > 0.5, s
    assert s['iou_15']['driveable_surface'] > 0.6


def test_simulated_foundation_model_beats_no_filter_and_naive(synth_root, tmp_path):
    # (the temporal gain is measured on the toy scene: test_engine.py::test_temporal_accumulation_gains_coverage)
    full = _score(synth_root, str(tmp_path / 'full'), 'sim')
    assert full['miou_15'] > 0.2 and full['geo_iou'] > 0.3, full
    nofilter = _score(synth_root, str(tmp_path / 'nofilt'), 'sim', 'no_conf_filter')
    naive = _score(synth_root, str(tmp_path / 'naive'), 'sim', 'naive')
    assert full['geo_iou'] > nofilter['geo_iou'] + 0.04  # the filter removes the FM's floating points
    assert full['geo_iou'] > naive['geo_iou'] and full['miou_15'] > naive['miou_15']
