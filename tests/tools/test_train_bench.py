"""tools/train_bench.py's plumbing on a tiny setting: 3 scenes (2 train, 1 val) of 3 keyframes, 2
cameras, one epoch of each training. The scores it writes are checked against a confusion matrix
counted here by hand from the files; every stage is skipped on a second run."""
import importlib.util
import json
import os
import pickle

import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

DATA = """
seed = 7
num_scenes = 3
num_frames = 3
cameras = ('CAM_FRONT', 'CAM_BACK')
image_hw = (60, 100)
map_hw = (60, 100)
lidar_azimuths = 600
val_every = 1
scene_layouts = (dict(seed=7), dict(seed=8, turn_deg=-60.0, num_pedestrians=14), dict(seed=9, straight_len=150.0))
"""

TRAIN = """
_base_ = [{base!r}]
cameras = ['CAM_FRONT', 'CAM_BACK']
max_epochs = 1
train_cfg = dict(max_epochs=1, val_interval=1)
param_scheduler = [dict(type='LinearLR', start_factor=0.5, by_epoch=False, begin=0, end=2)]
pipe = [
    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
    dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
]
train_dataloader = dict(dataset=dict(cameras=cameras, pipeline=pipe + [
    dict(type='LoadShelfOccLabels', train_mask='mask_camera'),
    dict(type='LoadShelfOccDepth', depth_root='depth/sim', downsample=16, max_depth=60.0),
    dict(type='PackShelfOccInputs', keys=['img'])]))
val_dataloader = dict(dataset=dict(cameras=cameras, pipeline=pipe + [
    dict(type='LoadShelfOccLabels', eval_mask='mask_camera'), dict(type='PackShelfOccInputs', keys=['img'])]))
test_dataloader = val_dataloader
default_hooks = dict(logger=dict(interval=1))
custom_hooks = []
"""


def _tool():
    spec = importlib.util.spec_from_file_location('train_bench', os.path.join(REPO, 'tools', 'train_bench.py'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _hand_scores(pred_root, gt_root, tokens):
    """mIoU15 and geometric IoU counted here: GT mask_camera voxels, GT others/other_flat removed for
    the 15-class mean, one confusion over all frames."""
    hist = np.zeros((18, 18), np.int64)
    for scene in os.listdir(gt_root):
        for tok in os.listdir(os.path.join(gt_root, scene)):
            if tok not in tokens:
                continue
            gt = np.load(os.path.join(gt_root, scene, tok, 'labels.npz'))
            pred = np.load(os.path.join(pred_root, scene, tok, 'labels.npz'))['semantics']
            m = gt['mask_camera'].astype(bool)
            for g, p in zip(gt['semantics'][m].ravel(), pred[m].ravel()):
                hist[g, p] += 1
    occ = np.arange(18) != 17
    tp = hist[np.ix_(occ, occ)].sum()
    geo = tp / (hist[occ].sum() + hist[:, occ].sum() - tp)
    h = hist.copy()
    h[[0, 12], :] = 0
    ious = []
    for c in [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 14, 15, 16]:
        den = h[c].sum() + h[:, c].sum() - h[c, c]
        if den:
            ious.append(h[c, c] / den)
    return np.mean(ious), geo


def test_tiny_bench_end_to_end_and_resume(tmp_path, capsys):
    (tmp_path / 'data.py').write_text(DATA)
    bench_cfg = os.path.join(REPO, 'configs', 'shelfocc',
                             'lss-c2h_r18-tiny-depth_1xb1-3e_shelfocc-synthbench_synthbench.py')
    (tmp_path / 'train.py').write_text(TRAIN.format(base=bench_cfg))
    out = tmp_path / 'bench'
    argv = ['--out-dir', str(out), '--data-config', str(tmp_path / 'data.py'), '--val-scenes', '1',
            '--config', str(tmp_path / 'train.py'), '--results', str(tmp_path / 'res.json')]
    tool = _tool()
    rec = tool.main(argv)

    data = out / 'data'
    splits = {s: pickle.load(open(data / 'infos' / f'train_bench_{s}.pkl', 'rb'))['data_list']
              for s in ('train', 'val')}
    assert {d['scene_name'] for d in splits['train']} == {'synth-0000', 'synth-0001'}
    assert {d['scene_name'] for d in splits['val']} == {'synth-0002'}
    tokens = {d['token'] for d in splits['val']}
    # labels of every scene; predictions of both models on every validation frame, Occ3D layout
    assert len(list((data / 'shelfocc' / 'gts').glob('*/*/labels.npz'))) == 9
    for name in ('pred_root', 'pred_root_gt'):
        got = {p.parent.name for p in (out / 'predictions' / os.path.basename(rec[name])).glob('*/*/labels.npz')}
        assert got == tokens
    saved = json.loads((out / 'results.json').read_text())
    for key in ('gt_root', 'label_root', 'pred_root'):
        assert os.path.isdir(saved[key])
    for name, root in (('labels', saved['label_root']), ('model', saved['pred_root']),
                       ('model_gt', saved['pred_root_gt'])):
        miou15, iou = _hand_scores(root, saved['gt_root'], tokens)
        assert saved['val'][name]['mIoU15'] == pytest.approx(miou15, abs=1e-9)
        assert saved['val'][name]['IoU'] == pytest.approx(iou, abs=1e-9)
        assert 0.0 <= saved['val'][name]['RayIoU'] <= 1.0
    # the labels model trained on the labels (and their own mask), the reference on the GT
    runs = {n: json.loads((out / f'work_{n}' / 'bench_run.json').read_text())['options'] for n in ('model', 'model_gt')}
    assert runs['model'] == [] and 'train_dataloader.dataset.train_on_gt=True' in runs['model_gt']
    assert [len(saved['learning_curve'][n]) for n in ('model', 'model_gt')] == [1, 1]
    assert saved['ran'] == {'data': True, 'labels': True, 'model': True, 'model_gt': True}
    assert [r['iter'] for r in saved['learning_curve']['model']] == [len(splits['train'])]
    # the learning curve over scenes: the labels model on the first training scene only, for the full
    # bench's 6 iterations (2 epochs of 3 frames, validated after the second), added to the results file
    entry = tool.main(argv + ['--train-scenes', '1'])
    one = pickle.load(open(data / 'infos' / 'train_bench_train_scenes1.pkl', 'rb'))['data_list']
    assert {d['scene_name'] for d in one} == {'synth-0000'} and len(one) == 3
    assert entry['train_scenes'] == ['synth-0000'] and entry['epochs'] == 2 and entry['iterations'] == 6
    assert entry['finished'] and [r['iter'] for r in entry['learning_curve']] == [6]
    pred1 = out / 'predictions' / 'model_scenes1'
    assert {p.parent.name for p in pred1.glob('*/*/labels.npz')} == tokens
    miou15, iou = _hand_scores(str(pred1), saved['gt_root'], tokens)
    assert entry['val']['model']['mIoU15'] == pytest.approx(miou15, abs=1e-9)
    assert entry['val']['model']['IoU'] == pytest.approx(iou, abs=1e-9)
    assert entry['val']['labels'] == saved['val']['labels']
    assert json.loads((tmp_path / 'res.json').read_text())['data']['scene_curve']['1']['val'] == entry['val']
    # a second run redoes nothing: same checkpoints, predictions reused, same scores; the scene run is kept
    capsys.readouterr()
    again = tool.main(argv)
    log = capsys.readouterr().out
    assert again['ran'] == {'data': False, 'labels': False, 'model': False, 'model_gt': False}
    assert log.count('predictions reused') == 2 and 'tools/train.py' not in log and 'tools/test.py' not in log
    assert log.count('finished run reused') == 2
    assert again['val'] == rec['val']
    assert json.loads((tmp_path / 'res.json').read_text())['data']['scene_curve']['1']['val'] == entry['val']
    with pytest.raises(SystemExit, match='--train-scenes 2: the bench has 2 training scenes'):
        tool.main(argv + ['--train-scenes', '2'])


def test_scene_schedule_keeps_the_full_benchs_iterations():
    """The bench's schedule (3 epochs of 192 iterations, a 20-iteration warm-up, cosine over the epochs)
    for 2 of 8 scenes (48 iterations per epoch) and 3 of 8 (72): epochs, validation and cosine scaled,
    the iteration-based warm-up kept."""
    from mmengine.config import Config
    _tool()  # loading the tool puts tools/ on sys.path, where train_bench_scenes lives
    from train_bench_scenes import scene_schedule
    cfg = Config(dict(train_cfg=dict(max_epochs=3, val_interval=1), param_scheduler=[
        dict(type='LinearLR', by_epoch=False, begin=0, end=20),
        dict(type='CosineAnnealingLR', T_max=3, by_epoch=True, begin=0, end=3, convert_to_iter_based=True)]))
    full = 3 * 192
    assert scene_schedule(cfg, full, 48) == (12, 4, [
        'train_cfg.max_epochs=12', 'train_cfg.val_interval=4', 'param_scheduler.1.begin=0',
        'param_scheduler.1.end=12', 'param_scheduler.1.T_max=12'])
    epochs, val_interval, _ = scene_schedule(cfg, full, 72)
    assert (epochs, val_interval) == (8, 3) and epochs * 72 >= full


def test_scene_split_takes_the_first_scenes_in_info_order():
    from train_bench_scenes import scene_split
    _tool()
    rows = [dict(scene_name=s, token=f'{s}-{i}') for s in ('b', 'a', 'c') for i in range(2)]
    infos, names = scene_split(dict(metainfo={}, data_list=rows), 2)
    assert names == ['b', 'a'] and [d['token'] for d in infos['data_list']] == ['b-0', 'b-1', 'a-0', 'a-1']
    for n in (0, 3):
        with pytest.raises(SystemExit, match=f'--train-scenes {n}: the bench has 3 training scenes'):
            scene_split(dict(metainfo={}, data_list=rows), n)


def test_score_latest_scores_an_unfinished_run_without_training(tmp_path):
    """--score-latest: an unfinished run (no checkpoint of its last epoch) is scored at its latest
    checkpoint and nothing is trained; a run without any checkpoint is refused by name."""
    from types import SimpleNamespace

    from mmengine.config import Config
    tool = _tool()
    cfg = Config(dict(train_cfg=dict(max_epochs=3), bench_data_root=str(tmp_path / 'data')))
    args = SimpleNamespace(overwrite=False, score_latest=True, config='unused.py')
    work = tmp_path / 'work_model'
    work.mkdir()
    (work / 'bench_run.json').write_text(json.dumps(dict(key='k1')))
    latest = str(work / 'epoch_1.pth')
    (work / 'last_checkpoint').write_text(latest)
    assert tool.prepare_run('model', args, cfg, str(work), 'k1') == (latest, None)    # nothing to launch
    assert (work / 'last_checkpoint').exists()
    args.score_latest = False                           # without the flag the same run is resumed
    ckpt, cmd = tool.prepare_run('model', args, cfg, str(work), 'k1')
    assert ckpt == str(work / 'epoch_3.pth') and cmd[cmd.index('--work-dir') + 1:][:2] == [str(work), '--resume']
    args.score_latest = True
    (work / 'last_checkpoint').unlink()
    with pytest.raises(SystemExit, match='work_model: --score-latest, but the run has no checkpoint yet'):
        tool.prepare_run('model', args, cfg, str(work), 'k1')
