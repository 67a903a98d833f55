#!/usr/bin/env python
"""`make train-demo`: train the tiny reference network on ShelfOcc labels of the synthetic sequence.

1. makes (or reuses) the synthetic sequence (tools/make_synthetic.py) and its ShelfOcc labels
   (tools/create_shelfocc_labels.py, from the simulated foundation-model caches);
2. trains the tiny config with tools/train.py on the CPU for the first ``--resume-at`` epochs,
   then continues with ``--resume`` to the end (the schedule is fixed by the config, so the two
   halves equal one uninterrupted run);
3. tests the last checkpoint with tools/test.py against the synthetic GT of the held-out frames
   (every 4th frame of the scene), saving predictions in the Occ3D layout;
4. scores the labels and the predictions on those held-out frames with the same code
   (shelfocc.scoring: Occ3D protocol over the GT mask_camera, RayIoU) and prints the
   labels-versus-model table; writes table.md and results.json to --out-dir;
5. writes the results file results/train_demo.json (command, machine, date, version, scores,
   losses and times; see shelfocc.results) and refreshes the README blocks rendered from it
   (tools/update_readmes.py). Only a run with the default arguments writes it (--out-dir aside):
   --results FILE keeps any other run, --no-results skips it.
"""
import argparse
import glob
import json
import os
import pickle
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r18-tiny-depth_1xb1-16e_shelfocc-synth_synth.py')


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out-dir', default='work_dirs/train_demo', help='work dir of the run')
    p.add_argument('--seq-dir', default='work_dirs/demo/synthetic',
                   help='synthetic data root (shared with make demo; generated when missing)')
    p.add_argument('--config', default=TINY)
    p.add_argument('--resume-at', type=int, default=None,
                   help='stop the first run after this epoch and --resume (default: half)')
    p.add_argument('--overwrite', action='store_true', help='regenerate sequence, labels and run')
    from shelfocc.results import add_arguments
    add_arguments(p, 'train_demo')
    return p.parse_args(argv)


def run(cmd, log=None):
    """Run a command from the repo root; stream its output to the console and, if given, append it
    to ``log`` too (mmengine's iteration lines: epoch, iteration, loss, ETA)."""
    shown = ['python' if c == sys.executable else os.path.relpath(c, REPO) if os.path.isabs(c) else c
             for c in cmd]
    print('  $ ' + ' '.join(shown), flush=True)
    if log is None:
        subprocess.run(cmd, check=True, cwd=REPO)
        return
    with open(log, 'a') as fh, subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                               text=True, bufsize=1) as proc:
        for line in proc.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            fh.write(line)
        code = proc.wait()
    if code:
        raise SystemExit(f'command failed ({code}); see {log}')


def read_losses(work_dir):
    """``[(epoch, iter, loss)]`` of every logged training step of every run in ``work_dir``."""
    rows = []
    for path in sorted(glob.glob(os.path.join(work_dir, '*', 'vis_data', 'scalars.json'))):
        with open(path) as fh:
            for line in fh:
                rec = json.loads(line)
                if 'loss' in rec:
                    rows.append((rec.get('epoch'), rec['iter'], rec['loss']))
    return sorted(rows, key=lambda r: r[1])


def fmt(v):
    return '   -  ' if v is None or v != v else f'{100 * v:6.2f}'


def main(argv=None):
    args = parse_args(argv)
    from shelfocc.results import Recorder
    recorder = Recorder(args, argv)
    from mmengine.config import Config

    from shelfocc.core.classes import OCC3D_CLASSES
    from shelfocc.fileio import write_bytes, write_json
    from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
    from shelfocc.scoring import evaluate_label_dirs

    seq = os.path.abspath(args.seq_dir)
    out = os.path.abspath(args.out_dir)
    work = os.path.join(out, 'work')
    os.makedirs(out, exist_ok=True)
    log = os.path.join(out, 'train_demo.log')
    times = {}

    t = time.perf_counter()
    print(f'[1/4] synthetic sequence and ShelfOcc labels -> {seq}', flush=True)
    cmd = [sys.executable, os.path.join(REPO, 'tools', 'make_synthetic.py'), '--out-dir', seq, '--quiet']
    regenerated = args.overwrite
    try:
        run(cmd + (['--overwrite'] if args.overwrite else []))
    except subprocess.CalledProcessError:
        # e.g. a root made by an older generator config: make it again, and its labels
        print('  the existing sequence does not match the generator config: regenerating', flush=True)
        run(cmd + ['--overwrite'])
        regenerated = True
    info_all = os.path.join(seq, 'infos', 'shelfocc_synthetic_infos.pkl')
    cfg = Config.fromfile(args.config)
    # the label set the config trains on (and the GT it validates on), as its datasets read them
    train_occ = os.path.join(seq, cfg.train_dataloader.dataset.data_prefix['occ'])
    if os.path.basename(os.path.normpath(train_occ)) != 'gts':
        raise SystemExit(f'{args.config}: train-demo makes the labels as <folder>/gts; the training '
                         f'label root {train_occ} is not such a folder')
    labels = os.path.dirname(os.path.normpath(train_occ))
    cmd = [sys.executable, os.path.join(REPO, 'tools', 'create_shelfocc_labels.py'), '--data-root', seq,
           '--info-file', info_all, '--depth-root', os.path.join(seq, 'depth', 'sim'),
           '--semantic-root', os.path.join(seq, 'semantics', 'sim'), '--out-dir', labels, '--quiet']
    run(cmd + (['--overwrite'] if regenerated else []))
    times['data'] = time.perf_counter() - t

    epochs = int(cfg.train_cfg.max_epochs)
    resume_at = args.resume_at or max(1, epochs // 2)
    root_opts = [f'{split}.dataset.data_root={seq}/' for split in
                 ('train_dataloader', 'val_dataloader', 'test_dataloader')]
    marker = os.path.join(out, 'config.txt')
    same_cfg = os.path.isfile(marker) and open(marker).read().strip() == os.path.abspath(args.config)
    if (args.overwrite or regenerated or not same_cfg) and os.path.isdir(work):
        import shutil
        shutil.rmtree(work)                     # checkpoints of another config or older data
    write_bytes(marker, (os.path.abspath(args.config) + '\n').encode())
    last = os.path.join(work, f'epoch_{epochs}.pth')
    t = time.perf_counter()
    print(f'[2/4] train {os.path.relpath(args.config, REPO)}: epochs 1-{resume_at}, then --resume '
          f'to {epochs} (also logged to {os.path.relpath(log, REPO)})', flush=True)
    train = [sys.executable, os.path.join(REPO, 'tools', 'train.py'), args.config, '--work-dir', work]
    if not os.path.isfile(last):
        if not os.path.isfile(os.path.join(work, f'epoch_{resume_at}.pth')):
            run(train + ['--cfg-options', f'train_cfg.max_epochs={resume_at}'] + root_opts, log)
        run(train + ['--resume', '--cfg-options'] + root_opts, log)
    times['train'] = time.perf_counter() - t
    ck = load_from_local_weights_only(last, map_location='cpu')   # no code runs (shelfocc.mm.engine.checkpoint)
    losses = read_losses(work)

    t = time.perf_counter()
    print('[3/4] test on the held-out frames against the synthetic GT', flush=True)
    pred = os.path.join(out, 'predictions')
    run([sys.executable, os.path.join(REPO, 'tools', 'test.py'), args.config, last, '--work-dir',
         os.path.join(out, 'test'), '--out-dir', pred, '--json', os.path.join(out, 'test_metrics.json'),
         '--cfg-options'] + root_opts, log)
    times['test'] = time.perf_counter() - t

    t = time.perf_counter()
    print('[4/4] labels vs model on the same held-out frames', flush=True)
    val_file = os.path.join(seq, cfg.val_dataloader.dataset.ann_file)
    with open(val_file, 'rb') as fh:
        tokens = [d['token'] for d in pickle.load(fh)['data_list']]
    gt = os.path.join(seq, cfg.val_dataloader.dataset.data_prefix['occ'])
    res = {}
    for name, root in (('ShelfOcc labels', os.path.join(labels, 'gts')), ('tiny model', pred)):
        res[name] = evaluate_label_dirs(root, gt, info_file=info_all, rayiou=True, tokens=tokens,
                                        allow_missing=False, progress=False)
    times['eval'] = time.perf_counter() - t

    cols = list(res)
    lines = [f'| held-out frames ({len(tokens)}) | ' + ' | '.join(cols) + ' |',
             '|---|' + '---|' * len(cols)]

    def row(label, get):
        lines.append(f'| {label} | ' + ' | '.join(fmt(get(res[c])) for c in cols) + ' |')
    row('mIoU (15 classes)', lambda r: r['occ3d']['miou_15'])
    row('mIoU (17 classes)', lambda r: r['occ3d']['miou_17'])
    row('geometric IoU', lambda r: r['occ3d']['geo_iou'])
    row('mRayIoU (17)', lambda r: r['rayiou']['mrayiou'])
    row('mRayIoU (15)', lambda r: r['rayiou']['mrayiou_15'])

    def at(scores, th):
        for key in (th, f'{th:g}', str(th)):
            if key in scores:
                return scores[key]
        return None

    for th in (1.0, 2.0, 4.0):
        row(f'RayIoU@{th:g} (17)', lambda r, th=th: at(r['rayiou']['rayiou'], th))
    for c in OCC3D_CLASSES[:17]:
        row(f'IoU {c}', lambda r, c=c: r['occ3d']['iou'][c])
    table = '\n'.join(lines)
    first, last_loss = (losses[0][2], losses[-1][2]) if losses else (float('nan'), float('nan'))
    summary = [
        f'loss: {first:.3f} (iter {losses[0][1] if losses else "-"}) -> {last_loss:.3f} '
        f'(iter {losses[-1][1] if losses else "-"})',
        f'checkpoint {os.path.relpath(last, REPO)}: epoch {ck["meta"]["epoch"]}, iter {ck["meta"]["iter"]} '
        f'(resumed at epoch {resume_at})',
        'time (s): ' + ', '.join(f'{k} {v:.0f}' for k, v in times.items()),
    ]
    text = table + '\n\n' + '\n'.join(summary) + '\n'
    print('\n' + text, flush=True)
    write_bytes(os.path.join(out, 'table.md'), text.encode())
    write_json(os.path.join(out, 'results.json'), dict(
        results={k: {kk: v[kk] for kk in ('num_frames', 'occ3d', 'rayiou')} for k, v in res.items()},
        losses=losses, times=times, resume_at=resume_at, epochs=epochs,
        checkpoint=dict(path=last, epoch=ck['meta']['epoch'], iter=ck['meta']['iter'])))
    recorder.save(results_data(res, losses, times, resume_at, epochs, ck['meta'], args.config))
    if not (last_loss < first):
        raise SystemExit('the training loss did not fall')
    return res


def results_data(res, losses, times, resume_at, epochs, ck_meta, config):
    """The ``data`` of results/train_demo.json: scores of labels and model, losses, times."""
    scores = {}
    for name, r in res.items():
        o, ray = r['occ3d'], r['rayiou']
        scores[name] = dict(num_frames=r['num_frames'],
                            occ3d={k: o[k] for k in ('miou_15', 'miou_17', 'geo_iou', 'iou')},
                            rayiou={k: ray[k] for k in ('mrayiou', 'mrayiou_15', 'rayiou')})
    config = os.path.relpath(os.path.abspath(config), REPO) if os.path.isabs(config) else config
    return dict(scores=scores, config=config, epochs=epochs, resume_at=resume_at,
                checkpoint=dict(epoch=ck_meta['epoch'], iter=ck_meta['iter']),
                losses=[list(r) for r in losses], times_s=dict(times))


if __name__ == '__main__':
    main()
