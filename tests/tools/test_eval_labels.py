"""tools/eval_labels.py and shelfocc.scoring on hand-made label folders."""
import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.fileio import InputError, save_labels
from shelfocc.scoring import evaluate_label_dirs, find_label_files, format_results

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..'))
CAR, TRUCK, ROAD, FREE = 4, 10, 11, 17


def _gt():
    sem = np.full((200, 200, 16), FREE, np.uint8)
    sem[90:110, 90:110, 1] = ROAD      # 400 road voxels
    sem[100:102, 100:102, 2] = CAR     # 4 car voxels
    mask = np.zeros_like(sem)
    mask[90:110, 90:110, 0:4] = 1
    return sem, mask


def _write(root, scene, token, sem, mask):
    save_labels(os.path.join(root, scene, token, 'labels.npz'), sem, mask, mask)


@pytest.fixture
def roots(tmp_path):
    gt_root, pred_root = str(tmp_path / 'occ3d' / 'gts'), str(tmp_path / 'pred')
    sem, mask = _gt()
    for tok in ('tok0', 'tok1', 'tok2'):
        _write(gt_root, 'scene-a', tok, sem, mask)
    wrong = sem.copy()
    wrong[100, 100:102, 2] = TRUCK        # 2 of the 4 car voxels called truck
    wrong[90:95, 90:110, 1] = TRUCK        # 100 of the 400 road voxels called truck
    wrong[150, 150, 5] = CAR               # outside mask_camera: not counted
    _write(pred_root, 'scene-a', 'tok0', wrong, mask)
    _write(pred_root, 'scene-a', 'tok1', sem, mask)
    infos = {'metainfo': {}, 'data_list': []}
    for i, tok in enumerate(('tok0', 'tok1', 'tok2')):
        e2g = np.eye(4)
        e2g[0, 3] = 5.0 * i
        l2e = np.eye(4)
        l2e[:3, 3] = [0.9, 0.0, 1.8]
        infos['data_list'].append(dict(token=tok, scene_name='scene-a', timestamp=1000 * i,
                                       ego2global=e2g, lidar_points=dict(lidar2ego=l2e)))
    info_file = str(tmp_path / 'infos.pkl')
    with open(info_file, 'wb') as f:
        pickle.dump(infos, f)
    return str(tmp_path / 'occ3d'), pred_root, info_file


def test_hand_counted_scores(roots):
    gt_root, pred_root, _ = roots
    res = evaluate_label_dirs(pred_root, gt_root, allow_missing=True, progress=False)
    assert res['num_frames'] == 2 and res['missing'] == ['scene-a/tok2']
    occ = res['occ3d']
    assert occ['iou']['car'] == pytest.approx(6 / 8)   # TP 4 + 2, FN 2
    assert occ['iou']['truck'] == 0.0                  # FP 2 + 100
    assert occ['iou']['driveable_surface'] == pytest.approx(700 / 800)  # TP 300 + 400, FN 100
    assert occ['iou']['bus'] is None                   # absent: NaN -> null
    assert occ['miou_17'] == pytest.approx((0.75 + 0.0 + 0.875) / 3)
    assert occ['miou_15'] == pytest.approx((0.75 + 0.0 + 0.875) / 3)
    # the published baselines' rescaling of a 17-class number: x 17/15
    assert occ['miou_17_sum_over_15'] == pytest.approx((0.75 + 0.0 + 0.875) / 3 * 17 / 15)
    assert occ['geo_iou'] == 1.0
    assert occ['num_voxels'] == 2 * 1600
    assert np.array(res['confusion'])[CAR, TRUCK] == 2
    table = format_results(res)
    assert 'mIoU' in table and '54.17' in table


def test_missing_predictions_are_an_error(roots):
    gt_root, pred_root, _ = roots
    with pytest.raises(InputError, match='scene-a/tok2'):
        evaluate_label_dirs(pred_root, gt_root, progress=False)
    res = evaluate_label_dirs(pred_root, gt_root, tokens=['tok1'], progress=False)
    assert res['num_frames'] == 1 and res['occ3d']['miou_17'] == 1.0


def test_bad_label_file_named(roots, tmp_path):
    gt_root, pred_root, _ = roots
    bad = os.path.join(pred_root, 'scene-a', 'tok2', 'labels.npz')
    os.makedirs(os.path.dirname(bad))
    np.savez(bad, semantics=np.zeros((200, 200, 8), np.uint8))
    with pytest.raises(InputError, match='tok2'):
        evaluate_label_dirs(pred_root, gt_root, progress=False)
    with pytest.raises(InputError, match='no <scene>'):
        find_label_files(str(tmp_path / 'pred' / 'scene-a' / 'tok0'))


def test_rayiou(roots):
    gt_root, pred_root, info_file = roots
    with pytest.raises(InputError, match='info-file'):
        evaluate_label_dirs(pred_root, gt_root, rayiou=True, allow_missing=True, progress=False)
    res = evaluate_label_dirs(pred_root, gt_root, info_file=info_file, rayiou=True, tokens=['tok1'],
                              progress=False)
    assert res['rayiou']['mrayiou'] == 1.0          # perfect prediction
    assert res['rayiou']['num_rays'] > 0
    res = evaluate_label_dirs(pred_root, gt_root, info_file=info_file, rayiou=True, allow_missing=True,
                              progress=False)
    assert res['rayiou']['iou']['1']['truck'] == 0.0  # truck rays only in the prediction
    assert 0.0 < res['rayiou']['iou']['1']['driveable_surface'] < 1.0
    assert 'RayIoU' in format_results(res)


def test_cli_writes_json(roots, tmp_path):
    gt_root, pred_root, _ = roots
    out = str(tmp_path / 'res.json')
    cmd = [sys.executable, os.path.join(ROOT, 'tools', 'eval_labels.py'), '--pred-root', pred_root,
           '--gt-root', gt_root, '--json', out, '--no-progress']
    bad = subprocess.run(cmd, capture_output=True, text=True)
    assert bad.returncode == 2 and 'tok2' in bad.stderr
    ok = subprocess.run(cmd + ['--allow-missing'], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert 'geometric IoU' in ok.stdout
    with open(out) as f:
        res = json.load(f)
    assert res['occ3d']['iou']['car'] == pytest.approx(0.75)
    # every mIoU convention printed under its name and key, the same number as in the JSON
    from shelfocc.core.metrics import MIOU_CONVENTIONS
    for key, label in MIOU_CONVENTIONS:
        line = [x for x in ok.stdout.splitlines() if x.startswith(label)]
        assert len(line) == 1 and line[0].endswith(f'[{key}]'), key
        assert f'{100 * res["occ3d"][key]:.2f}' in line[0]
    # --json naming a folder: refused before scoring, with the fix in the message, no traceback
    folder = tmp_path / 'scores_dir'
    folder.mkdir()
    d = subprocess.run(cmd[:-3] + ['--json', str(folder), '--allow-missing', '--no-progress'],
                       capture_output=True, text=True)
    assert d.returncode == 2 and 'Traceback' not in d.stderr
    assert d.stderr.strip() == (f'error: --json {folder} is a folder; give a file name, e.g. '
                                f'{folder / "scores.json"}')


def test_semantics_only_predictions(roots, tmp_path):
    gt_root, _, _ = roots
    sem, _ = _gt()
    pred_root = tmp_path / 'net'
    for tok, key in (('tok0', 'semantics'), ('tok1', 'pred'), ('tok2', 'semantics')):
        (pred_root / 'scene-a' / tok).mkdir(parents=True)
        np.savez(pred_root / 'scene-a' / tok / 'labels.npz', **{key: sem})
    res = evaluate_label_dirs(str(pred_root), gt_root, progress=False)
    assert res['num_frames'] == 3 and res['occ3d']['miou_17'] == 1.0
    np.savez(pred_root / 'scene-a' / 'tok2' / 'labels.npz', occ=sem)
    with pytest.raises(InputError, match='tok2.*no "semantics"'):
        evaluate_label_dirs(str(pred_root), gt_root, progress=False)
    np.savez(pred_root / 'scene-a' / 'tok2' / 'labels.npz', semantics=sem.astype(np.int32) + 1)
    with pytest.raises(InputError, match='tok2.*outside'):
        evaluate_label_dirs(str(pred_root), gt_root, progress=False)


def test_infos_without_poses_named(roots, tmp_path):
    gt_root, pred_root, info_file = roots
    with open(info_file, 'rb') as f:
        infos = pickle.load(f)
    del infos['data_list'][1]['lidar_points']
    bad = str(tmp_path / 'bad.pkl')
    with open(bad, 'wb') as f:
        pickle.dump(infos, f)
    with pytest.raises(InputError, match='tok1.*lidar_points'):
        evaluate_label_dirs(pred_root, gt_root, info_file=bad, rayiou=True, allow_missing=True,
                            progress=False)
    infos['data_list'] = infos['data_list'][:1]
    with open(bad, 'wb') as f:
        pickle.dump(infos, f)
    with pytest.raises(InputError, match='no info for 1 evaluated frames'):
        evaluate_label_dirs(pred_root, gt_root, info_file=bad, rayiou=True, allow_missing=True,
                            progress=False)


def test_cli_scores_another_class_list(tmp_path, capsys):
    """--preset occ3d-waymo and --meta: a 16 x 16 matrix over Waymo ids (free 15), hand-counted."""
    sys.path.insert(0, os.path.join(ROOT, 'tools'))
    import eval_labels

    from shelfocc.core.classes import OCC3D_WAYMO
    vehicle, road, free = 1, 13, 15
    gt = np.full((200, 200, 16), free, np.uint8)
    gt[0:10, 0:10, 1] = road                   # 100 road voxels
    gt[0:2, 0:2, 2] = vehicle                  # 4 vehicle voxels
    pred = gt.copy()
    pred[0, 0:2, 2] = free                     # 2 vehicle voxels missed
    mask = np.zeros_like(gt)
    mask[0:10, 0:10, 0:4] = 1
    save_labels(str(tmp_path / 'gt' / 's' / 't' / 'labels.npz'), gt, mask, mask, num_classes=16)
    save_labels(str(tmp_path / 'pred' / 's' / 't' / 'labels.npz'), pred, mask, mask, num_classes=16)
    out = str(tmp_path / 'r.json')
    base = ['--pred-root', str(tmp_path / 'pred'), '--gt-root', str(tmp_path / 'gt'), '--no-progress']
    assert eval_labels.main(base + ['--preset', 'occ3d-waymo', '--json', out]) == 0
    res = json.load(open(out))
    assert np.array(res['confusion']).shape == (16, 16)
    assert res['occ3d']['iou']['vehicle'] == pytest.approx(2 / 4) and res['occ3d']['iou']['road'] == 1.0
    assert res['occ3d']['miou'] == pytest.approx((0.5 + 1.0) / 2)   # the other 13 classes are absent: NaN
    assert 'occ3d-waymo classes' in capsys.readouterr().out
    meta = tmp_path / 'meta.json'
    meta.write_text(json.dumps({'grid': {'shape': [200, 200, 16]}, 'classes': OCC3D_WAYMO.to_dict()}))
    assert eval_labels.main(base + ['--meta', str(meta), '--json', out]) == 0
    assert json.load(open(out))['occ3d']['miou'] == pytest.approx(0.75)
    # read as Occ3D-nuScenes labels the files are valid ids but a different list: the default scores 18 x 18
    assert eval_labels.main(base + ['--json', out]) == 0 and len(json.load(open(out))['confusion']) == 18
    meta.write_text(json.dumps({'grid': {'shape': [200, 200, 16]}}))
    assert eval_labels.main(base + ['--meta', str(meta)]) == 2
    assert 'no valid "classes"' in capsys.readouterr().err
