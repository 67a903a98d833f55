#!/usr/bin/env python
"""`make train-bench`: does the reference network trained on ShelfOcc labels beat those labels?

Stages (each resumable: a finished stage whose inputs are unchanged is skipped, an interrupted one
continues):

1. data: the synthetic scenes of ``--data-config`` (default configs/synthetic/train_bench.py: 10
   scenes, each its own seed and layout) with the simulated foundation model of ``--fm-profile``
   (a robustness profile of shelfocc.synthetic.profiles) and their Occ3D GT, in <out-dir>/data;
   the last ``--val-scenes`` scenes are the validation set (infos/train_bench_{train,val}.pkl);
2. labels: the engine's labels of every scene (tools/create_shelfocc_labels.py, default engine
   configuration) in <out-dir>/data/shelfocc/gts; finished scenes of the same configuration hash
   are kept, a label set of another configuration is replaced;
3. training: ``--config`` on the labels (the loss mask is the labels' own mask_camera, the engine's
   visibility mask), then the same config on the GT (``data_prefix.occ='gts'``, ``train_on_gt=True``:
   the upper reference), each in its own work dir, resumed from its last checkpoint;
4. predictions of both models on the validation scenes (tools/test.py --out-dir, Occ3D layout);
5. scores on the validation scenes of the labels, the model and the GT-trained model (one code path,
   shelfocc.scoring: Occ3D protocol over the GT mask_camera, RayIoU), with the learning curve of both
   trainings (validation after every epoch); <out-dir>/results.json and table.md, and the results
   file results/train_bench.json (default workload only, see shelfocc.results) with its README block.

``--train-scenes N``: the learning curve over scenes. Trains the labels model only, on the first N
training scenes (infos/train_bench_train_scenes<N>.pkl; only these and the validation scenes are
labelled), for the full bench's number of iterations (epochs x 8 / N, validation at the same
iterations as the full bench), in <out-dir>/work_model_scenes<N> (resumed like the others), predicts
and scores it on the same validation scenes, and writes <out-dir>/results_scenes<N>.json and the
entry ``scene_curve[N]`` of the results file (whose full bench must have been scored on the same
data, labels and validation scenes).

The GT is read for validation only: the training on labels never sees it.
"""
import argparse
import dataclasses
import glob
import json
import os
import pickle
import shutil
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, 'tools'))
from train_bench_scenes import carry_scene_curve, digest, merge_into_results, scene_schedule, scene_split  # noqa: E402
from train_demo import fmt, read_losses, run  # noqa: E402

CONFIG = os.path.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r18-tiny-depth_1xb1-3e_shelfocc-synthbench_synthbench.py')
DATA_CONFIG = os.path.join(REPO, 'configs', 'synthetic', 'train_bench.py')
SPLITS = ('train', 'val')
#: the two trainings: name -> cfg-options on top of the config (besides the data root)
RUNS = {'model': [], 'model_gt': ['train_dataloader.dataset.data_prefix.occ=gts',
                                  'train_dataloader.dataset.train_on_gt=True']}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out-dir', default='work_dirs/train_bench', help='everything goes here')
    p.add_argument('--data-config', default=DATA_CONFIG, help='synthetic data config (shelfocc.synthetic)')
    p.add_argument('--fm-profile', default='default', help='simulated foundation-model profile')
    p.add_argument('--val-scenes', type=int, default=2, help='the last N scenes are the validation set')
    p.add_argument('--config', default=CONFIG, help='training config (trained on labels, then on the GT)')
    p.add_argument('--overwrite', action='store_true', help='redo every stage')
    p.add_argument('--sequential', action='store_true',
                   help='train the two models one after the other (default: both at once, cores // 2 threads each)')
    p.add_argument('--score-latest', action='store_true',
                   help='train nothing: score each run\'s latest checkpoint, finished or not (a run cut short '
                        'by the time available; recorded as such in results.json)')
    p.add_argument('--train-scenes', type=int, default=None, metavar='N',
                   help='learning curve over scenes: train the labels model on the first N training scenes only, '
                        'for the full bench\'s iterations (see above)')
    p.add_argument('--scene-schedule', choices=('iterations', 'epochs'), default='iterations',
                   help='with --train-scenes: train for as many iterations as the full bench (default), or '
                        'for the config\'s epochs (fewer iterations: data and iterations shrink together)')
    from shelfocc.results import add_arguments
    add_arguments(p, 'train_bench')
    return p.parse_args(argv)


def split_infos(all_infos: dict, val_scenes: int) -> dict:
    """``{'train': infos, 'val': infos}``: whole scenes, the last ``val_scenes`` (info order) for val."""
    scenes = list(dict.fromkeys(d['scene_name'] for d in all_infos['data_list']))
    if not 0 < val_scenes < len(scenes):
        raise SystemExit(f'--val-scenes {val_scenes}: the data has {len(scenes)} scenes; leave at least '
                         'one for training and one for validation')
    val = set(scenes[-val_scenes:])
    out = {}
    for split in SPLITS:
        keep = [d for d in all_infos['data_list'] if (d['scene_name'] in val) == (split == 'val')]
        out[split] = dict(metainfo=dict(all_infos['metainfo'], split=split), data_list=keep)
    return out


def make_data(args, data):
    """Stage 1: the synthetic root (regenerated when its config changed) and the scene split."""
    from shelfocc.fileio import InputError, write_pickle
    from shelfocc.synthetic import generate, load_config
    from shelfocc.synthetic.generator import INFO_STEM
    from shelfocc.synthetic.profiles import fm_profile
    cfg = load_config(args.data_config)
    cfg = dataclasses.replace(cfg, fm=fm_profile(args.fm_profile, cfg.map_hw))  # the profile at the config's maps
    try:
        s = generate(cfg, data, overwrite=args.overwrite, progress=False)
    except InputError as e:          # a root of another config (an older bench): make it again
        print(f'  {e}: regenerating', flush=True)
        s = generate(cfg, data, overwrite=True, progress=False)
    with open(os.path.join(data, 'infos', f'{INFO_STEM}.pkl'), 'rb') as fh:
        infos = pickle.load(fh)
    split = split_infos(infos, args.val_scenes)
    for name, d in split.items():
        write_pickle(os.path.join(data, 'infos', f'train_bench_{name}.pkl'), d)
    scenes = {k: sorted({d['scene_name'] for d in v['data_list']}) for k, v in split.items()}
    print(f'  {cfg.num_scenes} scenes x {cfg.num_frames} keyframes ({"reused" if s["skipped"] else "generated"});'
          f' train {scenes["train"]}, val {scenes["val"]}', flush=True)
    return cfg, split, scenes, not s['skipped']


def make_labels(data, overwrite, frames, scenes=None):
    """Stage 2: the engine's labels of every scene (of ``scenes`` only, when given: ``frames`` is then
    theirs); returns ``(configuration hash, whether any scene was labelled)``."""
    from shelfocc.labelgen.config import config_hash
    from shelfocc.runs.options import engine_config_from
    chash = config_hash(engine_config_from(None, {}))     # what create_shelfocc_labels.py runs
    out = os.path.join(data, 'shelfocc')
    try:
        with open(os.path.join(out, 'meta.json')) as fh:
            old = json.load(fh).get('config_hash')
    except (OSError, ValueError):
        old = None
    stale = old is not None and old != chash
    if stale:
        print(f'  {out}: labels of configuration {old} replaced by {chash}', flush=True)
    present = 0 if stale or overwrite else sum(len(glob.glob(os.path.join(out, 'gts', sc, '*', 'labels.npz')))
                                               for sc in scenes or ['*'])
    run([sys.executable, os.path.join(REPO, 'tools', 'create_shelfocc_labels.py'), '--data-root', data,
         '--info-file', os.path.join(data, 'infos', 'shelfocc_synthetic_infos.pkl'),
         '--depth-root', os.path.join(data, 'depth', 'sim'), '--semantic-root', os.path.join(data, 'semantics', 'sim'),
         '--out-dir', out, '--quiet'] + (['--overwrite'] if overwrite or stale else [])
        + (['--scenes', *scenes] if scenes else []))
    with open(os.path.join(out, 'meta.json')) as fh:      # the hash the labels were made with
        return json.load(fh)['config_hash'], present < frames


def prepare_run(name, args, cfg, work, key, options=None, epochs=None):
    """Stage 3, one training run in ``work``: a run of another key (config, data, labels) is removed, a
    finished one kept, an interrupted one resumed. Returns ``(last checkpoint, command)``; the command
    trains (or resumes) the run, None when there is nothing to train. ``options`` (default
    ``RUNS[name]``) and ``epochs`` (default the config's) for a run outside :data:`RUNS`."""
    options = RUNS[name] if options is None else options
    from shelfocc.fileio import write_json
    marker = os.path.join(work, 'bench_run.json')
    try:
        with open(marker) as fh:
            same = json.load(fh).get('key') == key
    except (OSError, ValueError):
        same = False
    if (args.overwrite or not same) and os.path.isdir(work):
        shutil.rmtree(work)
    os.makedirs(work, exist_ok=True)
    write_json(marker, dict(key=key, run=name, options=options))
    epochs = int(cfg.train_cfg.max_epochs if epochs is None else epochs)
    last = os.path.join(work, f'epoch_{epochs}.pth')
    if os.path.isfile(last):
        print(f'  {name}: finished run reused ({os.path.relpath(last, REPO)})', flush=True)
        return last, None
    if args.score_latest:
        try:
            with open(os.path.join(work, 'last_checkpoint')) as fh:
                latest = fh.read().strip()
        except OSError:
            raise SystemExit(f'{work}: --score-latest, but the run has no checkpoint yet') from None
        print(f'  {name}: unfinished run, its latest checkpoint scored ({latest})', flush=True)
        return latest, None
    resume = ['--resume'] if os.path.isfile(os.path.join(work, 'last_checkpoint')) else []
    return last, ([sys.executable, os.path.join(REPO, 'tools', 'train.py'), args.config, '--work-dir', work]
                  + resume + ['--cfg-options'] + root_options(cfg) + options)


def train_all(cmds, args, log):
    """Run the training commands ``{name: (command, log file)}``: by default all at once, each with
    ``cores // runs`` threads (two single-threaded trainings on 2 cores: a multi-threaded process on
    shared cores loses most of its time waiting for its threads), with ``--sequential`` one after the
    other with torch's default threads, streamed to the console and ``log``."""
    if args.sequential or len(cmds) < 2:
        for cmd, _ in cmds.values():
            run(cmd, log)
        return
    threads = str(max(1, (os.cpu_count() or 1) // len(cmds)))
    env = dict(os.environ, OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
    procs = {}
    for name, (cmd, path) in cmds.items():
        print(f'  $ {" ".join(os.path.relpath(c, REPO) if os.path.isabs(c) else c for c in cmd[1:])} '
              f'> {path} ({threads} thread(s))', flush=True)
        fh = open(path, 'a')
        procs[name] = (subprocess.Popen(cmd, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT, env=env), fh, path)
    failed = []
    for name, (proc, fh, path) in procs.items():
        code = proc.wait()
        fh.close()
        if code:
            failed.append(f'{name} (exit status {code}; see {path})')
    if failed:
        raise SystemExit('training failed: ' + ', '.join(failed))


def checkpoint_meta(path):
    """``{file, epoch, iter}`` of a checkpoint (loaded weights-only: no code runs)."""
    from shelfocc.mm.engine.checkpoint import load_from_local_weights_only
    meta = load_from_local_weights_only(path, map_location='cpu')['meta']
    return dict(file=os.path.basename(path), epoch=int(meta['epoch']), iter=int(meta['iter']))


def root_options(cfg):
    return [f'{s}.dataset.data_root={cfg.bench_data_root}/' for s in ('train_dataloader', 'val_dataloader',
                                                                       'test_dataloader')]


def predict(name, args, cfg, ckpt, pred, tokens, log):
    """Stage 4: the model's predictions on the validation scenes (skipped when complete for ``ckpt``)."""
    from shelfocc.fileio import write_json
    from shelfocc.fileio.paths import find_label_files
    st = os.stat(ckpt)
    key = dict(checkpoint=os.path.abspath(ckpt), size=st.st_size, mtime=st.st_mtime_ns)
    marker = pred.rstrip('/') + '.json'
    try:
        with open(marker) as fh:
            done = json.load(fh) == key
    except (OSError, ValueError):
        done = False
    if done and {k[1] for k in find_label_files(pred)} >= set(tokens):
        print(f'  {name}: predictions reused', flush=True)
        return
    if os.path.isdir(pred):
        shutil.rmtree(pred)
    run([sys.executable, os.path.join(REPO, 'tools', 'test.py'), args.config, ckpt, '--work-dir',
         os.path.join(os.path.dirname(pred), f'test_{name}'), '--out-dir', pred, '--cfg-options']
        + root_options(cfg), log)
    write_json(marker, key)


def learning_curve(work, iters_per_epoch):
    """``[{epoch, iter, mIoU15, IoU}]`` of the validation after every epoch (the training's scalars;
    a resumed run's logs included)."""
    rows = {}
    for path in sorted(glob.glob(os.path.join(work, '*', 'vis_data', 'scalars.json'))):
        with open(path) as fh:
            for line in fh:
                rec = json.loads(line)
                if 'occ/mIoU_15' in rec:
                    e = int(rec['step'])
                    rows[e] = dict(epoch=e, iter=e * iters_per_epoch, mIoU15=rec['occ/mIoU_15'] / 100,
                                   IoU=rec['occ/IoU'] / 100)
    return [rows[e] for e in sorted(rows)]


def iters_per_epoch(cfg, n_frames):
    """Training iterations per epoch: the training frames (or the dataset's ``indices``) per batch."""
    ind = cfg.train_dataloader.dataset.get('indices')
    n = ind if isinstance(ind, int) else len(ind) if ind is not None else n_frames
    return -(-n // int(cfg.train_dataloader.batch_size))


def portable_path(path):
    """``path`` relative to the repository or the working directory (results files hold no
    machine-local paths), else its base name."""
    for base in (REPO, os.getcwd()):
        rel = os.path.relpath(os.path.abspath(path), base)
        if not rel.startswith('..'):
            return rel
    return os.path.basename(path)


def summarize(res):
    """The results.json entry of one scored folder: headline figures and the details."""
    o, r = res['occ3d'], res['rayiou']
    return dict(mIoU15=o['miou_15'], IoU=o['geo_iou'], RayIoU=r['mrayiou'], mIoU17=o['miou_17'],
                mIoU17_sum_over_15=o['miou_17_sum_over_15'], RayIoU15=r['mrayiou_15'],
                RayIoU_at=r['rayiou'], iou=o['iou'], num_frames=res['num_frames'])


ROWS = (('mIoU (15 classes, GT others/other_flat removed)', 'mIoU15'), ('mIoU (17 classes)', 'mIoU17'),
        ('geometric IoU', 'IoU'), ('mRayIoU (17 classes, 1/2/4 m)', 'RayIoU'), ('mRayIoU (15 classes)', 'RayIoU15'))
COLUMNS = (('labels', 'ShelfOcc labels'), ('model', 'model on labels'), ('model_gt', 'model on GT'))


def table(val, classes=('driveable_surface', 'sidewalk', 'terrain', 'manmade', 'vegetation', 'car',
                        'pedestrian')):
    """``{'head', 'rows'}`` of the validation scores in %, cells formatted (the README block's table)."""
    rows = [[label] + [fmt(val[k][key]).strip() for k, _ in COLUMNS] for label, key in ROWS]
    rows += [[f'IoU {c}'] + [fmt(val[k]['iou'][c]).strip() for k, _ in COLUMNS] for c in classes]
    return dict(head=[f'validation ({val["labels"]["num_frames"]} frames, 2 held-out scenes)']
                + [c for _, c in COLUMNS], rows=rows)


def scene_bench(args, argv, recorder, cfg, cfg_key, b):
    """``--train-scenes N`` (stages 3-5 of one scene run): the labels model trained on the first N
    training scenes for the full bench's iterations, its predictions and scores on the validation scenes
    (with the labels'), <out-dir>/results_scenes<N>.json and the results file's ``scene_curve[N]``."""
    from shelfocc.fileio import write_json, write_pickle
    from shelfocc.results import command_line
    from shelfocc.scoring import evaluate_label_dirs
    n, out, data, split, times, ran = args.train_scenes, b['out'], b['data'], b['split'], b['times'], b['ran']
    infos, names = scene_split(split['train'], n)
    write_pickle(os.path.join(data, 'infos', f'train_bench_train_scenes{n}.pkl'), infos)
    full_iters = int(cfg.train_cfg.max_epochs) * iters_per_epoch(cfg, len(split['train']['data_list']))
    ipe = iters_per_epoch(cfg, len(infos['data_list']))
    epochs, val_interval, opts = scene_schedule(cfg, full_iters, ipe, args.scene_schedule)
    opts = [f'train_dataloader.dataset.ann_file=infos/train_bench_train_scenes{n}.pkl'] + opts
    name = f'model_scenes{n}' + ('_epochs' if args.scene_schedule == 'epochs' else '')
    t = time.perf_counter()
    work, pred = os.path.join(out, f'work_{name}'), os.path.join(out, 'predictions', name)
    print(f'[3/5] train {name}: the labels of {names}, {epochs} epochs of {ipe} iterations '
          f'(the full bench: {full_iters}); {" ".join(opts)}', flush=True)
    ckpt, cmd = prepare_run(name, args, cfg, work, digest(dict(cfg_key, run=opts, train_scenes=names)),
                            options=opts, epochs=epochs)
    ran[name] = cmd is not None
    if cmd:
        train_all({name: (cmd, os.path.join(out, f'train_{name}.log'))}, args, b['log'])
    times['train'] = time.perf_counter() - t
    t = time.perf_counter()
    print(f'[4/5] predictions of {name} on the validation scenes', flush=True)
    tokens = [d['token'] for d in split['val']['data_list']]
    predict(name, args, cfg, ckpt, pred, tokens, b['log'])
    times['test'], t = time.perf_counter() - t, time.perf_counter()
    print('[5/5] scores on the validation scenes', flush=True)
    val = {k: summarize(evaluate_label_dirs(root, os.path.join(data, 'gts'), rayiou=True, tokens=tokens,
                                            info_file=os.path.join(data, 'infos', 'shelfocc_synthetic_infos.pkl'),
                                            allow_missing=False, progress=False))
           for k, root in (('labels', os.path.join(data, 'shelfocc', 'gts')), ('model', pred))}
    times['eval'] = time.perf_counter() - t
    meta = checkpoint_meta(ckpt)
    entry = dict(num_scenes=n, train_scenes=names, train_frames=len(infos['data_list']), epochs=epochs,
                 val_interval=val_interval, schedule=args.scene_schedule, options=opts, scored_checkpoint=meta,
                 iterations=meta['iter'],
                 finished=meta['epoch'] >= epochs, val=val, learning_curve=learning_curve(work, ipe),
                 losses=[list(r) for r in read_losses(work)], label_config_hash=b['chash'],
                 data_digest=digest(b['dcfg'].to_dict()), val_scenes=b['scenes']['val'],
                 train_config=os.path.relpath(os.path.abspath(args.config), REPO), pred_root=portable_path(pred),
                 times_s=times, ran=ran, command=command_line(argv), date=recorder.date, machine=recorder.machine,
                 commit=recorder.commit, note=args.note)
    write_json(os.path.join(out, f'results_scenes{n}.json'), entry)
    print(f'\n{name} ({meta["iter"]} iterations): ' + ', '.join(
        f'{k} {fmt(val["model"][k]).strip()} (labels {fmt(val["labels"][k]).strip()})'
        for k in ('mIoU15', 'IoU', 'RayIoU')), flush=True)
    path = scene_results_path(args)
    if path:
        merge_into_results(path, name.removeprefix('model_scenes'), entry)
    return entry


def scene_results_path(args):
    """The results file a scene run adds its entry to: ``--results``, else the default one when every
    other workload argument is at its default; None with ``--no-results`` or otherwise."""
    from shelfocc.results import changed_arguments, results_dir
    if args.no_results:
        return None
    if args.results:
        return args.results
    changed = [k for k in changed_arguments(args, args._results_parser) if k not in ('train_scenes', 'scene_schedule')]
    if changed:
        print(f'results file not written: non-default arguments ({", ".join(changed)}); pass --results FILE',
              flush=True)
        return None
    return os.path.join(results_dir(), 'train_bench.json')


def main(argv=None):
    args = parse_args(argv)
    from shelfocc.results import Recorder
    recorder = Recorder(args, argv)
    from mmengine.config import Config

    from shelfocc.fileio import write_bytes, write_json
    from shelfocc.scoring import evaluate_label_dirs
    out = os.path.abspath(args.out_dir)
    data = os.path.join(out, 'data')
    os.makedirs(out, exist_ok=True)
    log = os.path.join(out, 'train_bench.log')
    times, ran = {}, {}

    t = time.perf_counter()
    print(f'[1/5] synthetic scenes -> {data}', flush=True)
    dcfg, split, scenes, ran['data'] = make_data(args, data)
    times['data'] = time.perf_counter() - t
    t = time.perf_counter()
    print(f'[2/5] ShelfOcc labels -> {os.path.join(data, "shelfocc")}', flush=True)
    # a scene run labels only the scenes it trains and validates on
    need = None if args.train_scenes is None else scene_split(split['train'], args.train_scenes)[1] + scenes['val']
    chash, ran['labels'] = make_labels(data, args.overwrite, len(need or range(dcfg.num_scenes)) * dcfg.num_frames,
                                       need)
    times['labels'] = time.perf_counter() - t

    cfg = Config.fromfile(args.config)
    cfg.bench_data_root = data
    occ = cfg.train_dataloader.dataset.data_prefix['occ']
    if os.path.normpath(occ) != os.path.join('shelfocc', 'gts'):
        raise SystemExit(f'{args.config}: the bench writes the labels to <data>/shelfocc/gts; the config '
                         f'trains on {occ}')
    with open(args.config) as fh:
        cfg_key = dict(config=portable_path(args.config), text=fh.read(), dump=cfg.pretty_text,
                       data=digest(dcfg.to_dict()), labels=chash, val_scenes=scenes['val'])
    tokens = [d['token'] for d in split['val']['data_list']]
    if args.train_scenes is not None:
        return scene_bench(args, argv, recorder, cfg, cfg_key,
                           dict(out=out, data=data, log=log, split=split, scenes=scenes, chash=chash, dcfg=dcfg,
                                times=times, ran=ran))
    ckpts, curves, losses = {}, {}, {}
    t = time.perf_counter()
    cmds = {}
    for name in RUNS:
        work = os.path.join(out, f'work_{name}')
        print(f'[3/5] train {name} ({os.path.relpath(args.config, REPO)} {" ".join(RUNS[name])})', flush=True)
        ckpts[name], cmd = prepare_run(name, args, cfg, work, digest(dict(cfg_key, run=RUNS[name])))
        ran[name] = cmd is not None
        if cmd:
            cmds[name] = (cmd, os.path.join(out, f'train_{name}.log'))
    train_all(cmds, args, log)
    times['train'] = time.perf_counter() - t
    for name in RUNS:
        work = os.path.join(out, f'work_{name}')
        curves[name] = learning_curve(work, iters_per_epoch(cfg, len(split['train']['data_list'])))
        losses[name] = read_losses(work)
    roots = dict(gt_root=os.path.join(data, 'gts'), label_root=os.path.join(data, 'shelfocc', 'gts'),
                 pred_root=os.path.join(out, 'predictions', 'model'),
                 pred_root_gt=os.path.join(out, 'predictions', 'model_gt'))
    t = time.perf_counter()
    print('[4/5] predictions on the validation scenes', flush=True)
    predict('model', args, cfg, ckpts['model'], roots['pred_root'], tokens, log)
    predict('model_gt', args, cfg, ckpts['model_gt'], roots['pred_root_gt'], tokens, log)
    times['test'] = time.perf_counter() - t

    t = time.perf_counter()
    print('[5/5] scores on the validation scenes', flush=True)
    info_all = os.path.join(data, 'infos', 'shelfocc_synthetic_infos.pkl')
    val = {}
    for name, root in (('labels', roots['label_root']), ('model', roots['pred_root']),
                       ('model_gt', roots['pred_root_gt'])):
        val[name] = summarize(evaluate_label_dirs(root, roots['gt_root'], info_file=info_all, rayiou=True,
                                                  tokens=tokens, allow_missing=False, progress=False))
    times['eval'] = time.perf_counter() - t
    beats = {k: val['model'][k] > val['labels'][k] for k in ('mIoU15', 'IoU')}
    scored = {name: checkpoint_meta(ckpts[name]) for name in RUNS}
    iters = {name: scored[name]['iter'] for name in RUNS}
    config = dict(data_config=os.path.relpath(os.path.abspath(args.data_config), REPO), fm_profile=args.fm_profile,
                  data=dcfg.to_dict(), scenes=scenes, train_config=os.path.relpath(os.path.abspath(args.config), REPO),
                  runs=RUNS, epochs=int(cfg.train_cfg.max_epochs), iterations=iters, scored_checkpoints=scored,
                  label_config_hash=chash,
                  train_mask='mask_camera of the training label files (the engine\'s visibility mask for '
                             '"model"; the GT\'s for "model_gt", train_on_gt=True)',
                  budget='about 30 min wall for the whole bench on 2 quiet CPU cores (see the config\'s header)')
    record = dict(roots, val=val, beats_labels=beats, learning_curve=curves, config=config, times_s=times,
                  ran=ran, losses={k: [list(r) for r in v] for k, v in losses.items()})
    write_json(os.path.join(out, 'results.json'), record)
    tab = table(val)
    lines = ['| ' + ' | '.join(tab['head']) + ' |', '|---|' + '---|' * len(COLUMNS)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in tab['rows']]
    text = '\n'.join(lines) + '\n\nmodel beats its labels: ' + ', '.join(f'{k} {v}' for k, v in beats.items()) \
        + '\ntime (s): ' + ', '.join(f'{k} {v:.0f}' for k, v in times.items()) + '\n'
    print('\n' + text, flush=True)
    write_bytes(os.path.join(out, 'table.md'), text.encode())
    portable = {k: portable_path(v) for k, v in roots.items()}
    recorder.save(carry_scene_curve(recorder.path(), dict(
        portable, val=val, beats_labels=beats, learning_curve=curves, config=config, table=tab, times_s=times,
        ran=ran, losses={k: [list(r) for r in v] for k, v in losses.items()})))
    return record


if __name__ == '__main__':
    main()
