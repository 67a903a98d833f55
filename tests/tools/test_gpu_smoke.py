"""tools/gpu_smoke.sh and its report, on the CPU: the no-GPU branch, the arguments, the GPU branch with a
fake ``python`` on PATH (what dist_train.sh / dist_test.sh receive, checked argument by argument; the
training writes a hand-made log), and the log parsing against figures worked out by hand."""
import json
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(REPO, 'tools', 'gpu_smoke.sh')
FULL = 'configs/shelfocc/lss-c2h_r50_fpn_8xb4-24e_shelfocc-nus_occ3d-nus.py'

# a training of 4 iterations as mmengine writes it: one JSON record per iteration (and one validation record)
SCALARS = [dict(lr=1e-4, data_time=1.5, loss=4.0, loss_occ=3.0, time=2.0, memory=1000, epoch=1, iter=1, step=1),
           dict(lr=2e-4, data_time=0.1, loss=3.5, time=0.5, memory=3000, epoch=1, iter=2, step=2),
           dict(lr=3e-4, data_time=0.1, loss=3.0, time=0.25, memory=2500, epoch=1, iter=3, step=3),
           dict(**{'occ/mIoU_15': 1.0}, step=1),
           dict(lr=4e-4, data_time=0.1, loss=2.5, time=0.25, memory=2900, epoch=1, iter=4, step=4)]
# the same as text lines (mmengine's format), 2 epochs of 2 iterations
_HEAD = '2026/12/23 10:00:00 - mmengine - INFO - '
TEXT = ''.join(_HEAD + line + '\n' for line in [
    'Epoch(train) [1][1/2]  lr: 1.0000e-04  eta: 0:00:06  time: 2.0000  data_time: 1.5000  memory: 1000  '
    'grad_norm: 3.2  loss: 4.0000  loss_occ: 3.0000',
    'Epoch(train) [1][2/2]  lr: 2.0000e-04  eta: 0:00:01  time: 0.5000  data_time: 0.1000  memory: 3000  loss: 3.5000',
    'Saving checkpoint at 1 epochs',
    'Epoch(train) [2][1/2]  lr: 3.0000e-04  eta: 0:00:00  time: 0.2500  data_time: 0.1000  memory: 2500  loss: 3.0000',
    'Epoch(train) [2][2/2]  lr: 4.0000e-04  eta: 0:00:00  time: 0.2500  data_time: 0.1000  memory: 2900  loss: 2.5000'])

FAKE_PYTHON = r'''
import json, os, sys
a = sys.argv[1:]
with open(os.environ['SMOKE_CALLS'], 'a') as fh:
    fh.write(json.dumps(dict(argv=a, pythonpath=os.environ.get('PYTHONPATH', ''))) + '\n')
if a[:2] == ['-m', 'torch.distributed.run'] and a[a.index('--launcher') - 2].endswith('train.py'):
    work = a[a.index('--work-dir') + 1]
    os.makedirs(os.path.join(work, 'ts', 'vis_data'))
    with open(os.path.join(work, 'ts', 'vis_data', 'scalars.json'), 'w') as fh:
        fh.write(os.environ['SMOKE_SCALARS'])
    open(os.path.join(work, 'epoch_1.pth'), 'wb').close()
elif a[:2] == ['-m', 'torch.distributed.run'] and '--json' in a:  # the smoke's test pass asks for the metrics
    with open(a[a.index('--json') + 1], 'w') as fh:
        json.dump({'occ/mIoU_15': 12.5, 'occ/IoU': 40.0, 'ray/RayIoU': 7.25, 'occ/num_frames': 3}, fh)
'''


def _bin(tmp_path, gpu):
    """A PATH with the fake ``python`` (records its calls) and a PYTHON for the script's own steps: the
    real interpreter, whose probe is answered 'a GPU' when ``gpu``."""
    b = tmp_path / 'bin'
    b.mkdir()
    (b / 'fake_python.py').write_text(FAKE_PYTHON)
    (b / 'python').write_text(f'#!/bin/bash\nexec {sys.executable} {b / "fake_python.py"} "$@"\n')
    probe = 'if [ "${1##*/}" = gpu_smoke_report.py ] && [ "$2" = probe ]; then echo "Fake GPU 80GB"; exit 0; fi\n'
    (b / 'py').write_text('#!/bin/bash\n' + (probe if gpu else '') + f'exec {sys.executable} "$@"\n')
    for f in ('python', 'py'):
        os.chmod(b / f, 0o755)
    env = dict(os.environ, PATH=f'{b}:{os.environ["PATH"]}', PYTHON=str(b / 'py'), SMOKE_CALLS=str(tmp_path / 'calls'),
               SMOKE_SCALARS=''.join(json.dumps(r) + '\n' for r in SCALARS), CUDA_VISIBLE_DEVICES='', PYTHONPATH='')
    return env


def _calls(tmp_path):
    p = tmp_path / 'calls'
    return [json.loads(line) for line in p.read_text().splitlines()] if p.exists() else []


def _smoke(env, *args, cwd=REPO):
    return subprocess.run(['bash', SMOKE, *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=300)


def test_no_gpu_runs_nothing_and_says_so(tmp_path):
    env = _bin(tmp_path, gpu=False)            # the real probe; CUDA_VISIBLE_DEVICES='' hides any GPU
    r = _smoke(env, '--work-dir', str(tmp_path / 'w'))
    assert r.returncode == 0, r.stderr
    assert 'no CUDA GPU' in r.stdout and 'nothing run' in r.stdout
    assert _calls(tmp_path) == [] and not (tmp_path / 'w').exists()
    r = _smoke(env, '--require-gpu')
    assert r.returncode == 3 and 'no CUDA GPU' in r.stderr and '--require-gpu' in r.stderr
    assert _calls(tmp_path) == []


@pytest.mark.parametrize('args,message', [
    (['--bogus'], "unknown argument '--bogus'"), (['--iters'], '--iters needs a value'),
    (['--iters', '0'], "--iters must be a positive integer, got '0'"),
    (['--test-samples', 'x'], "--test-samples must be a positive integer, got 'x'")])
def test_bad_arguments_are_refused_before_anything_runs(tmp_path, args, message):
    env = _bin(tmp_path, gpu=True)
    r = _smoke(env, *args)
    assert r.returncode == 2 and message in r.stderr
    assert _calls(tmp_path) == []


def test_help_lists_the_options(tmp_path):
    r = _smoke(_bin(tmp_path, gpu=True), '--help')
    assert r.returncode == 0
    for opt in ('--data-root', '--ann-file', '--val-ann-file', '--iters', '--test-samples', '--require-gpu'):
        assert opt in r.stdout
    assert 'default data/nuscenes/' in r.stdout and 'default shelfocc_nuscenes_infos_train.pkl' in r.stdout


def test_missing_info_file_is_named(tmp_path):
    r = _smoke(_bin(tmp_path, gpu=True), '--data-root', str(tmp_path / 'nus'))
    assert r.returncode == 2 and f'{tmp_path / "nus"}/shelfocc_nuscenes_infos_train.pkl not found' in r.stderr
    assert _calls(tmp_path) == []


def test_gpu_branch_drives_dist_train_and_dist_test(tmp_path):
    """With a (fake) GPU: dist_train.sh then dist_test.sh, each one torch.distributed.run on 1 process with
    the options passed through; the report prints the figures of the hand-made log."""
    env = _bin(tmp_path, gpu=True)
    data = tmp_path / 'my data'                 # a space: the arguments must survive both scripts
    data.mkdir()
    for f in ('tr.pkl', 'va.pkl'):
        (data / f).write_bytes(b'')
    work = tmp_path / 'work'
    r = _smoke(env, '--data-root', str(data), '--ann-file', 'tr.pkl', '--val-ann-file', 'va.pkl', '--iters', '4',
               '--test-samples', '3', '--work-dir', str(work), '--no-pretrained')
    assert r.returncode == 0, r.stdout + r.stderr
    train, test = _calls(tmp_path)
    launch = ['-m', 'torch.distributed.run', '--nnodes=1', '--node_rank=0', '--master_addr=127.0.0.1',
              '--nproc_per_node=1', '--master_port=29500']
    root = f'{data}/'
    assert train['argv'][:7] == launch and test['argv'][:7] == launch
    assert train['argv'][7:12] == [os.path.join(REPO, 'tools', 'train.py'), FULL, '--launcher', 'pytorch',
                                   '--work-dir'] and train['argv'][12] == str(work / 'train')
    opts = train['argv'][train['argv'].index('--cfg-options') + 1:]
    assert {f'{s}.dataset.data_root={root}' for s in ('train_dataloader', 'val_dataloader', 'test_dataloader')} \
        <= set(opts)
    # 4 iterations of the config's batch of 4: one epoch of 16 samples, every iteration logged, no validation
    assert {'train_dataloader.dataset.ann_file=tr.pkl', 'train_dataloader.dataset.indices=16',
            'train_cfg.max_epochs=1', 'train_cfg.val_begin=2', 'default_hooks.logger.interval=1',
            'log_processor.window_size=1', 'model.img_backbone.init_cfg=None'} <= set(opts)
    assert test['argv'][7:11] == [os.path.join(REPO, 'tools', 'test.py'), FULL, str(work / 'train' / 'epoch_1.pth'),
                                  '--launcher']
    topts = test['argv'][test['argv'].index('--cfg-options') + 1:]
    assert {'test_dataloader.dataset.ann_file=va.pkl', 'test_dataloader.dataset.indices=3'} <= set(topts)
    assert train['pythonpath'].split(':')[0] == os.path.join(REPO, 'tools', '..')
    # times 2, 0.5, 0.25, 0.25 s: 3 iterations in 1 s after the first, 4 in 3 s with it; peak 3000 MB
    out = r.stdout
    assert 'iterations/s: 3.000 (iterations 2-4); 1.333 with the first' in out
    assert 'peak GPU memory: 3000 MB (2.93 GiB' in out
    assert 'loss at iteration 1: 4.0000' in out and 'loss at iteration 4: 2.5000' in out
    assert 'test: occ/mIoU_15 12.50, occ/IoU 40.00, ray/RayIoU 7.25, occ/num_frames 3.00' in out


def test_smoke_overrides_build_on_the_full_size_config(tmp_path):
    """The options the smoke passes (recorded above) apply to the full-size config, and its model builds
    on the CPU without data."""
    pytest.importorskip('mmdet3d')
    from mmdet3d.registry import MODELS
    from mmengine.config import Config, DictAction
    env = _bin(tmp_path, gpu=True)
    (tmp_path / 'd').mkdir()
    for f in ('shelfocc_nuscenes_infos_train.pkl', 'shelfocc_nuscenes_infos_val.pkl'):
        (tmp_path / 'd' / f).write_bytes(b'')
    r = _smoke(env, '--data-root', str(tmp_path / 'd'), '--no-pretrained', '--work-dir', str(tmp_path / 'w'))
    # the fake training logs 4 iterations: the report refuses it (50 asked)
    assert r.returncode == 1 and 'the training logged up to iteration 4, not 50' in r.stderr
    argv = _calls(tmp_path)[0]['argv']
    import argparse
    p = argparse.ArgumentParser()
    p.add_argument('--cfg-options', nargs='+', action=DictAction)
    opts = p.parse_args(argv[argv.index('--cfg-options'):]).cfg_options
    cfg = Config.fromfile(os.path.join(REPO, FULL))
    cfg.merge_from_dict(opts)
    assert cfg.train_dataloader.dataset.indices == 50 * cfg.train_dataloader.batch_size == 200
    assert (cfg.train_cfg.max_epochs, cfg.train_cfg.val_begin) == (1, 2) and cfg.model.img_backbone.init_cfg is None
    from mmdet3d.utils import register_all_modules

    import shelfocc.mm  # noqa: F401
    register_all_modules(init_default_scope=True)
    model = MODELS.build(cfg.model)
    assert sum(p.numel() for p in model.parameters()) > 20e6          # ResNet-50 alone has 23.5 M


def _report():
    sys.path.insert(0, os.path.join(REPO, 'tools'))
    import gpu_smoke_report
    return gpu_smoke_report


def test_report_parses_scalars_and_the_text_log_alike(tmp_path):
    rep = _report()
    (tmp_path / 'a' / 'ts' / 'vis_data').mkdir(parents=True)
    (tmp_path / 'a' / 'ts' / 'vis_data' / 'scalars.json').write_text(''.join(json.dumps(r) + '\n' for r in SCALARS))
    (tmp_path / 'b' / '20261223_100000').mkdir(parents=True)
    (tmp_path / 'b' / '20261223_100000' / '20261223_100000.log').write_text(TEXT)
    for d in ('a', 'b'):
        recs, _ = rep.training_records(str(tmp_path / d))
        assert sorted(recs) == [1, 2, 3, 4]
        s = rep.summarize(recs, expect_iters=4)
        assert s['iters_per_s'] == pytest.approx(3 / 1.0) and s['iters_per_s_all'] == pytest.approx(4 / 3.0)
        assert (s['peak_memory_mb'], s['loss_first'], s['loss_last']) == (3000, 4.0, 2.5)
    with pytest.raises(SystemExit, match='logged up to iteration 4, not 50'):
        rep.summarize(recs, expect_iters=50)
    sparse = {i: dict(loss=1.0, time=1.0, iter=i) for i in (10, 20, 30)}
    with pytest.raises(SystemExit, match='logged at iterations'):
        rep.summarize(sparse, expect_iters=30)
    assert rep.summarize({1: dict(loss=2.0, iter=1)})['peak_memory_mb'] is None       # a CPU log: no memory
    with pytest.raises(SystemExit, match='no mmengine log'):
        rep.training_records(str(tmp_path / 'empty'))
    (tmp_path / 'c' / 't' / 'vis_data').mkdir(parents=True)
    (tmp_path / 'c' / 't' / 'vis_data' / 'scalars.json').write_text('{"loss": 1, "iter": 1}\n{oops\n')
    with pytest.raises(SystemExit, match=r'scalars.json:2: not a JSON record'):
        rep.training_records(str(tmp_path / 'c'))


def test_dist_scripts_pass_their_arguments_through(tmp_path):
    env = dict(_bin(tmp_path, gpu=False), NNODES='2', NODE_RANK='1', PORT='29511', MASTER_ADDR='10.0.0.2')
    for script, head in (('dist_train.sh', ['cfg.py', '3']), ('dist_test.sh', ['cfg.py', 'ck.pth', '3'])):
        r = subprocess.run(['bash', os.path.join(REPO, 'tools', script), *head, '--work-dir', 'a b',
                            '--cfg-options', 'x=1', 'y=[1, 2]'], env=env, capture_output=True, text=True, timeout=60,
                           cwd=tmp_path)  # the relative work dir lands in the test's own folder
        assert r.returncode == 0, r.stderr
    (train, test) = _calls(tmp_path)
    launch = ['-m', 'torch.distributed.run', '--nnodes=2', '--node_rank=1', '--master_addr=10.0.0.2',
              '--nproc_per_node=3', '--master_port=29511']
    rest = ['--launcher', 'pytorch', '--work-dir', 'a b', '--cfg-options', 'x=1', 'y=[1, 2]']
    assert train['argv'] == launch + [os.path.join(REPO, 'tools', 'train.py'), 'cfg.py'] + rest
    assert test['argv'] == launch + [os.path.join(REPO, 'tools', 'test.py'), 'cfg.py', 'ck.pth'] + rest
