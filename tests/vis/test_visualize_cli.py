"""tools/visualize_labels.py writes the PNGs."""
import os
import subprocess
import sys

import cv2
import numpy as np

from shelfocc.fileio import save_labels
from shelfocc.vis.runner import visualize_label_dirs

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..'))


def _labels(seed):
    rng = np.random.default_rng(seed)
    sem = np.full((200, 200, 16), 17, np.uint8)
    sem[:, :, 2] = 11
    sem[90:100, 60:70, 3:6] = 4
    sem[rng.random((200, 200, 16)) < 0.002] = 15
    mask = np.zeros_like(sem)
    mask[50:150, 50:150] = 1
    return sem, mask


def _write(root, scene, token, seed):
    sem, mask = _labels(seed)
    save_labels(os.path.join(root, scene, token, 'labels.npz'), sem, mask, mask)


def test_cli_writes_pngs(tmp_path):
    lab, gt, out = str(tmp_path / 'lab'), str(tmp_path / 'occ3d' / 'gts'), str(tmp_path / 'vis')
    for i, tok in enumerate(('t0', 't1')):
        _write(lab, 'scene-x', tok, i)
        _write(gt, 'scene-x', tok, 10 + i)
    cmd = [sys.executable, os.path.join(ROOT, 'tools', 'visualize_labels.py'), '--labels', lab,
           '--gt', str(tmp_path / 'occ3d'), '--out-dir', out, '--max-frames', '1', '--no-progress']
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    names = sorted(os.listdir(os.path.join(out, 'scene-x')))
    assert names == ['t0_3d.png', 't0_bev.png', 't0_compare.png', 't0_mask.png']
    bev = cv2.imread(os.path.join(out, 'scene-x', 't0_bev.png'))
    assert bev.shape[1] == 400 and bev.shape[0] > 400   # 200 cells x 2 px, plus title and legend
    cmp_ = cv2.imread(os.path.join(out, 'scene-x', 't0_compare.png'))
    assert cmp_.shape[1] == 3 * 400 + 2 * 4
    bad = subprocess.run(cmd[:-3] + ['--tokens', 'nope'], capture_output=True, text=True)
    assert bad.returncode == 2 and 'nope' in bad.stderr


def test_runner_without_gt_and_3d(tmp_path):
    _write(str(tmp_path / 'lab'), 's', 't', 0)
    paths = visualize_label_dirs(str(tmp_path / 'lab'), str(tmp_path / 'o'), with_3d=False,
                                 progress=False, scale=1)
    assert sorted(os.path.basename(p) for p in paths) == ['t_bev.png', 't_mask.png']
    assert cv2.imread(paths[0]).shape[1] == 200


def test_names_carry_the_frame_index(tmp_path):
    """With infos, files are named ``<frame>_<token>`` by time order (not token order), and the label
    set's own ``shelfocc_infos.pkl`` is found beside its ``gts/``."""
    from shelfocc.fileio import write_pickle
    root = tmp_path / 'set'
    times = {'zz': 1, 'aa': 2, 'mm': 0}                     # time order: mm, zz, aa
    for i, tok in enumerate(times):
        _write(str(root / 'gts'), 'scene-y', tok, i)
    write_pickle(str(root / 'shelfocc_infos.pkl'), dict(metainfo={}, data_list=[
        dict(token=t, scene_name='scene-y', timestamp=ts) for t, ts in times.items()]))
    paths = visualize_label_dirs(str(root / 'gts'), str(tmp_path / 'o'), with_3d=False, progress=False,
                                 scale=1, max_frames=2)
    assert [os.path.basename(p) for p in paths] == ['000_mm_bev.png', '000_mm_mask.png',
                                                    '001_zz_bev.png', '001_zz_mask.png']
    mask = cv2.imread(paths[1])
    assert mask.shape[0] > 200 + 24 + 18            # panel, title and (at least) one legend row
