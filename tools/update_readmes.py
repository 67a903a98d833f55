#!/usr/bin/env python
"""`make readme`: render the README blocks of measured figures from the results files.

Every figure in README.md, projects/ShelfOcc/README.md, benchmarks/README.md and docs/*.md sits
in a block

    <!-- results:NAME -->
    ... generated from results/<file>.json, never edited by hand ...
    <!-- /results -->

that this tool re-renders from the committed results files (results/*.json, written by the
command each file records: tools/demo.py, tools/train_demo.py, tools/measure_setup.py,
benchmarks/bench_*.py; those
commands call this tool after writing). A block whose results file is missing says which command
writes it. A results file without its own block function below is rendered from its
``data['table']`` (``head``, ``rows``) when it has one. ``--check`` changes nothing and exits 1
when a README differs from its rendering (tests/tools/test_readme_results.py asserts the same).

    python tools/update_readmes.py            # rewrite the blocks in place
    python tools/update_readmes.py --check    # exit 1 if any README is stale
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, 'results')
BLOCK = re.compile(r'(<!-- results:([\w-]+) -->\n)(.*?)(<!-- /results -->)', re.S)


def readme_files(root=REPO):
    """The files whose figures must come from results files (repository-relative)."""
    files = ['README.md', 'projects/ShelfOcc/README.md', 'benchmarks/README.md']
    files += sorted(os.path.relpath(p, root) for p in glob.glob(os.path.join(root, 'docs', '*.md')))
    return [f for f in files if os.path.isfile(os.path.join(root, f))]


def load_all(results_dir=RESULTS):
    out = {}
    for path in sorted(glob.glob(os.path.join(results_dir, '*.json'))):
        with open(path) as f:
            out[os.path.splitext(os.path.basename(path))[0]] = json.load(f)
    return out


# ---------------------------------------------------------------- formatting helpers

def pct(v, nd=2):
    return 'n/a' if v is None or v != v else f'{100 * v:.{nd}f}'


def num(v, nd=2):
    return '' if v is None or v != v else f'{v:.{nd}f}'


def mega(v, nd=2):
    return '' if v is None else f'{v / 1e6:.{nd}f} M'


def table(head, rows):
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    lines += ['| ' + ' | '.join(str(c) for c in r) + ' |' for r in rows]
    return '\n'.join(lines)


def when(rec):
    d = rec['date']
    return d[:10] + ' ' + d[11:16] + ' UTC' if 'T' in d else d


def provenance(rec, source, up):
    """One paragraph: command, date, machine, version; the results file it comes from."""
    m = rec['machine']
    load = m.get('loadavg_1_5_15')
    load = f', load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) at the start' \
        if load else ''
    commit = f', commit {rec["commit"]}' if rec.get('commit') else ''
    text = (f'Measured {when(rec)} by `{rec["command"]}` on {m["cpu_model"]}, {m["cores"]} logical cores'
            f'{load}; shelfocc {rec["version"]}{commit}. From [`results/{source}.json`]'
            f'({up}results/{source}.json).')
    if rec.get('note'):
        text += f' Note: {rec["note"].strip()}'
    return text


def missing(source, command):
    return f'_Not measured yet: `{command}` writes `results/{source}.json`._'


# ---------------------------------------------------------------- blocks

DEMO_CLASSES = ('driveable_surface', 'sidewalk', 'terrain', 'manmade', 'vegetation', 'car', 'pedestrian')


def block_demo(res, up=''):
    rec = res.get('demo')
    if rec is None:
        return missing('demo', 'python tools/demo.py')
    d = rec['data']
    head = ['variant', 'mIoU15', 'mIoU17', 'IoU', 'dyn-in-free'] + list(DEMO_CLASSES) + ['engine s']
    rows = []
    for name in d.get('order') or sorted(d['variants']):
        r = d['variants'][name]
        o = r['occ3d']
        rows.append([name, pct(o['miou_15']), pct(o['miou_17']), pct(o['geo_iou']), pct(r['dynamic_in_free'])]
                    + [pct(o['iou_15'].get(c, o['iou'].get(c))) for c in DEMO_CLASSES] + [num(r['seconds'], 1)])
    frames = {r['num_frames'] for r in d['variants'].values()}
    times = f'sequence generation {d["generation_s"]:.0f} s'
    if d.get('total_s') is not None:
        times += f'; {d["total_s"]:.0f} s in all, renders included'
    return '\n\n'.join([
        provenance(rec, 'demo', up),
        table(head, rows),
        f'{"/".join(str(f) for f in sorted(frames))} keyframes scored per variant; `engine s` is the label '
        f'engine\'s wall time per variant ({times}). Verdict printed by the demo: *{d["verdict"]}*.'])


def _minutes(s):
    return f'{s / 60:.1f} min'


def _gb(b):
    return f'{b / 1e9:.1f} GB' if b >= 1e8 else f'{b / 1e6:.0f} MB'


def _failures(step):
    """`` - exit status N, failed: ...`` for a step that failed (the test ids when recorded)."""
    if not step.get('returncode'):
        return ''
    names = ', '.join(f'`{t}`' for t in step.get('failed_tests') or [])
    return f'; exit status {step["returncode"]}' + (f', failed: {names}' if names else '')


def block_setup(res, up=''):
    rec = res.get('setup')
    if rec is None:
        return missing('setup', 'python tools/measure_setup.py --work-dir DIR')
    d = rec['data']
    st = d['steps']
    demo, test, again = st['demo'], st['test'], st.get('setup_again')
    errors = sum(s['pip_error_lines'] for s in st.values())
    text = (f'In a fresh copy of the tree with a fresh venv (Python {d["python"]}): `make demo` took '
            f'{_minutes(demo["seconds"])} (light install, numba kernels compiled on first use, the demo) and '
            f'left {_gb(demo["outputs_bytes"])} in `work_dirs/demo`; `make test` took {_minutes(test["seconds"])} '
            f'(full install, lint, the test suite: {test["pytest_summary"] or "no summary"}'
            f'{_failures(test)}); the venv holds {_gb(d["venv_bytes"])}.')
    if again:
        text += (f' A second `make test` with nothing changed spends {again["seconds"]:.1f} s before its tests '
                 f'(`make setup-full lint`: {again["pip_installs"]} pip installs, the set-up steps skipped by '
                 f'their stamps).')
    text += f' pip printed {errors} `ERROR` lines in all.'
    return '\n\n'.join([provenance(rec, 'setup', up), text])


TRAIN_ROWS = (
    ('mIoU (15 classes)', lambda r: r['occ3d']['miou_15']),
    ('mIoU (17 classes)', lambda r: r['occ3d']['miou_17']),
    ('geometric IoU', lambda r: r['occ3d']['geo_iou']),
    ('mRayIoU (17)', lambda r: r['rayiou']['mrayiou']),
    ('mRayIoU (15)', lambda r: r['rayiou']['mrayiou_15']),
)
TRAIN_CLASSES = ('driveable_surface', 'terrain', 'manmade', 'vegetation', 'car')


def _rayiou_at(r, th):
    s = r['rayiou']['rayiou']
    for key in (f'{th:g}', str(th), f'{th:.1f}'):
        if key in s:
            return s[key]
    return None


def _train(res):
    rec = res.get('train_demo')
    if rec is None:
        return None, None
    d = rec['data']
    losses = d['losses']
    return rec, dict(d=d, first=losses[0], last=losses[-1], labels=d['scores']['ShelfOcc labels'],
                     model=d['scores']['tiny model'], frames=d['scores']['tiny model']['num_frames'])


def _stage_order(k):
    order = ('data', 'train', 'test', 'eval')
    return (order.index(k) if k in order else len(order), k)


def block_train_demo(res, up=''):
    rec, t = _train(res)
    if rec is None:
        return missing('train_demo', 'make train-demo')
    d, lab, mod = t['d'], t['labels'], t['model']
    rows = [[name, pct(fn(lab)), pct(fn(mod))] for name, fn in TRAIN_ROWS]
    rows += [[f'RayIoU@{th:g} (17)', pct(_rayiou_at(lab, th)), pct(_rayiou_at(mod, th))] for th in (1.0, 2.0, 4.0)]
    rows += [[f'IoU {c}', pct(lab['occ3d']['iou'][c]), pct(mod['occ3d']['iou'][c])] for c in TRAIN_CLASSES]
    better = [c for c, v in mod['occ3d']['iou'].items()
              if c in lab['occ3d']['iou'] and v == v and lab['occ3d']['iou'][c] == lab['occ3d']['iou'][c]
              and v > lab['occ3d']['iou'][c]]
    iters = d['checkpoint']['iter']
    times = d['times_s']
    return '\n\n'.join([
        provenance(rec, 'train_demo', up),
        f'Config `{os.path.basename(d["config"])}`, {d["epochs"]} epochs = {iters} iterations, resumed at '
        f'epoch {d["resume_at"]}; scores in % on the {t["frames"]} held-out frames:',
        table([f'held-out frames ({t["frames"]})', 'ShelfOcc labels', 'tiny model'], rows),
        f'Training loss {t["first"][2]:.2f} (iteration {t["first"][1]}) -> {t["last"][2]:.2f} (iteration '
        f'{t["last"][1]}); the checkpoint ends at epoch {d["checkpoint"]["epoch"]}, iteration {iters}. '
        f'Classes where the model\'s IoU exceeds its labels\': {", ".join(better) or "none"}. '
        'Wall time (s): ' + ', '.join(f'{k} {times[k]:.0f}' for k in sorted(times, key=_stage_order))
        + (f' ({times["train"] / iters:.2f} s per training iteration, process start-up included).'
           if times.get('train') else '.')])


def block_train_demo_summary(res, up=''):
    rec, t = _train(res)
    if rec is None:
        return missing('train_demo', 'make train-demo')
    d, lab, mod = t['d'], t['labels'], t['model']
    return (f'`make train-demo` ({when(rec)}, {rec["machine"]["cores"]} cores, `results/train_demo.json`): '
            f'{d["epochs"]} epochs, {d["checkpoint"]["iter"]} iterations, resumed at epoch {d["resume_at"]}, '
            f'{sum(d["times_s"].values()):.0f} s in all; the loss fell from {t["first"][2]:.2f} to '
            f'{t["last"][2]:.2f}. On the {t["frames"]} held-out frames: mIoU15 {pct(mod["occ3d"]["miou_15"], 1)} '
            f'(model) vs {pct(lab["occ3d"]["miou_15"], 1)} (its labels), IoU {pct(mod["occ3d"]["geo_iou"], 1)} vs '
            f'{pct(lab["occ3d"]["geo_iou"], 1)}.')


def _reused(stage, ran):
    """Whether a train-bench stage was made by an earlier run (``ran`` says which stages ran)."""
    if stage == 'train':
        return not any(ran.get(n, True) for n in ('model', 'model_gt'))
    return not ran.get(stage.removeprefix('train_'), True)


def block_train_bench(res, up=''):
    rec = res.get('train_bench')
    if rec is None:
        return missing('train_bench', 'make train-bench')
    d = rec['data']
    c, val, t, ran = d['config'], d['val'], d['times_s'], d.get('ran', {})
    frames = c['data']['num_frames']
    curve = {n: {r['epoch']: r for r in d['learning_curve'][n]} for n in ('model', 'model_gt')}
    rows = [[e, curve['model'][e]['iter'], pct(curve['model'][e]['mIoU15']), pct(curve['model'][e]['IoU']),
             pct(curve['model_gt'].get(e, {}).get('mIoU15')), pct(curve['model_gt'].get(e, {}).get('IoU'))]
            for e in sorted(curve['model'])]
    beats = ', '.join(f'{k} {"yes" if v else "no"}' for k, v in d['beats_labels'].items())
    gap = {k: 100 * (val['model'][k] - val['labels'][k]) for k in ('mIoU15', 'IoU')}
    return '\n\n'.join([
        provenance(rec, 'train_bench', up),
        f'{len(c["scenes"]["train"])} training and {len(c["scenes"]["val"])} validation scenes of {frames} '
        f'keyframes (`{c["data_config"]}`, simulated foundation model `{c["fm_profile"]}`); config '
        f'`{os.path.basename(c["train_config"])}`, {c["epochs"]} epochs per training; scored checkpoints: '
        + '; '.join(f'{n} epoch {k["epoch"]}, iteration {k["iter"]}' + (' (run cut short)' if k['epoch'] < c['epochs']
                                                                        else '')
                    for n, k in c.get('scored_checkpoints', {}).items())
        + f'; scores in % on the validation scenes (labels `{d["label_root"]}`, predictions '
        f'`{d["pred_root"]}` and `{d["pred_root_gt"]}`, GT `{d["gt_root"]}`):',
        table(d['table']['head'], d['table']['rows']),
        f'The model beats its labels: {beats} (model - labels: mIoU15 {gap["mIoU15"]:+.2f}, IoU {gap["IoU"]:+.2f}). '
        'Learning curve (validation after every epoch, Occ3D protocol, %):',
        table(['epoch', 'iteration', 'model mIoU15', 'model IoU', 'model on GT mIoU15', 'model on GT IoU'], rows),
        'Wall time (s): ' + ', '.join(f'{k} {v:.0f}' + (' (reused)' if _reused(k, ran) else '') for k, v in t.items())
        + f'; {sum(t.values()) / 60:.1f} min in all (a stage marked reused was made by an earlier run).']
        + _scene_curve(d))


def _scene_curve(d):
    """The learning curve over scenes (``tools/train_bench.py --train-scenes N``): one row per run, the full
    bench as the last, and the validation of every run at the full bench's validation iterations."""
    runs = {(e['num_scenes'], e.get('schedule') == 'epochs'): e for e in d.get('scene_curve', {}).values()}
    if not runs:
        return []
    c, val = d['config'], d['val']
    full = (len(c['scenes']['train']), False)
    runs[full] = dict(train_frames=full[0] * c['data']['num_frames'], iterations=c['iterations']['model'],
                      val=dict(model=val['model'], labels=val['labels']), learning_curve=d['learning_curve']['model'],
                      scored_checkpoint=c['scored_checkpoints']['model'], epochs=c['epochs'])
    keys = ('mIoU15', 'IoU', 'RayIoU')
    order = sorted(runs)

    def name(k):
        return f'{k[0]}' + (f' ({runs[k]["epochs"]} epochs)' if k[1] else '')
    rows = [[name(k), runs[k]['train_frames'], runs[k]['iterations']
             if runs[k]['scored_checkpoint']['epoch'] >= runs[k]['epochs'] else f'{runs[k]["iterations"]} (cut short)']
            + [pct(runs[k]['val']['model'][m]) for m in keys]
            + [f'{100 * (runs[k]["val"]["model"][m] - runs[k]["val"]["labels"][m]):+.2f}' for m in keys] for k in order]
    iters = sorted({r['iter'] for e in runs.values() for r in e['learning_curve']})
    curve = {k: {r['iter']: r for r in e['learning_curve']} for k, e in runs.items()}
    crow = [[name(k)] + [f'{pct(curve[k][i]["mIoU15"])} / {pct(curve[k][i]["IoU"])}' if i in curve[k] else ''
                         for i in iters] for k in order]
    same = [k for k in order if not k[1]]
    lo, hi = same[0], same[-1]
    gain = {m: 100 * (runs[hi]['val']['model'][m] - runs[lo]['val']['model'][m]) for m in keys}
    lab = runs[full]['val']['labels']
    prov = '; '.join(f'{name(k)}: `{runs[k]["command"]}`, {when(runs[k])}'
                     + (f' ({runs[k]["note"].strip()})' if runs[k].get('note') else '') for k in order
                     if 'command' in runs[k])
    return [f'Learning curve over scenes (`tools/train_bench.py --train-scenes N`: the model on the labels of the '
            f'first N training scenes, trained for as many iterations as the full bench unless epochs are named, '
            f'scored on the same validation scenes; N = {full[0]} is the full bench above; {prov}). Scores in %; '
            f'the labels score {pct(lab["mIoU15"])} mIoU15, {pct(lab["IoU"])} IoU, {pct(lab["RayIoU"])} mRayIoU:',
            table(['training scenes', 'training keyframes', 'iterations', 'model mIoU15', 'model IoU',
                   'model mRayIoU', 'model - labels mIoU15', 'model - labels IoU', 'model - labels mRayIoU'], rows),
            f'From {lo[0]} to {hi[0]} training scenes at the same iterations the model\'s scores change by mIoU15 '
            f'{gain["mIoU15"]:+.2f}, IoU {gain["IoU"]:+.2f}, mRayIoU {gain["RayIoU"]:+.2f}. Per class (model IoU, %; '
            'the labels\' in the last row):',
            table(['training scenes'] + list(DEMO_CLASSES),
                  [[name(k)] + [pct(runs[k]['val']['model']['iou'][c]) for c in DEMO_CLASSES] for k in order]
                  + [['labels'] + [pct(lab['iou'][c]) for c in DEMO_CLASSES]]),
            'Validation during training (mIoU15 / IoU, %, Occ3D protocol):',
            table(['training scenes'] + [f'iteration {i}' for i in iters], crow)]


def block_train_bench_iterations(res, up=''):
    """The learning curve over iterations: the 12-epoch run (``results/train_bench_12e.json``) beside the
    3-epoch bench (``results/train_bench.json``) on the same data, labels and validation scenes."""
    rec = res.get('train_bench_12e')
    if rec is None:
        return missing('train_bench_12e', 'python tools/train_bench.py --config configs/shelfocc/'
                       'lss-c2h_r18-tiny-depth_1xb1-12e_shelfocc-synthbench_synthbench.py --out-dir '
                       'work_dirs/train_bench_12e --results results/train_bench_12e.json')
    runs = [('12 epochs', rec)] + ([('3 epochs', res['train_bench'])] if 'train_bench' in res else [])
    rows = []
    for name, r in runs:
        lc = r['data']['learning_curve']
        gt = {e['iter']: e for e in lc['model_gt']}
        rows += [[name, e['epoch'], e['iter'], pct(e['mIoU15']), pct(e['IoU']),
                  pct(gt.get(e['iter'], {}).get('mIoU15')), pct(gt.get(e['iter'], {}).get('IoU'))]
                 for e in lc['model']]
    keys = ('mIoU15', 'IoU', 'RayIoU')
    final = [[f'{who} ({name})', *[pct(r['data']['val'][who][k]) for k in keys]]
             for name, r in runs for who in ('model', 'model_gt')]
    lab = rec['data']['val']['labels']
    final.append(['labels', *[pct(lab[k]) for k in keys]])
    t = rec['data']['times_s']
    return '\n\n'.join([
        provenance(rec, 'train_bench_12e', up),
        'Validation after every epoch (Occ3D protocol, %; `model` trained on the labels, `model_gt` on the GT; '
        'each run with its own cosine schedule over its epochs):',
        table(['run', 'epoch', 'iteration', 'model mIoU15', 'model IoU', 'model_gt mIoU15', 'model_gt IoU'], rows),
        'The scored checkpoints (the last of each run) against the labels, in %:',
        table(['', 'mIoU15', 'IoU', 'mRayIoU'], final),
        'Wall time of the 12-epoch run (s): ' + ', '.join(f'{k} {v:.0f}' for k, v in t.items())
        + f'; {sum(t.values()) / 60:.1f} min in all.'])


def block_bench_engine(res, up='', key='bench_engine', command='python benchmarks/bench_engine.py'):
    rec = res.get(key)
    if rec is None:
        return missing(key, command)
    d = rec['data']
    rows = [[r['frames'], f'{r["map_hw"][0]} x {r["map_hw"][1]}',
             ', '.join(x for x in (r.get('static_fusion'), r.get('config')) if x) or 'default', mega(r['rays'], 1),
             num(r['wall_s']), num(r['cpu_s']), num(r['peak_rss_gib']), num(r['octomap_static_s'], 1) or 'n/a',
             f'{r["default_over_this"]:.2f}x' if r.get('default_over_this') else '']
            for r in d['rows']]
    runs = {r.get('repeat', 1) for r in d['rows']}
    note = f' Medians of {max(runs)} timed runs per configuration, taken in turns.' if max(runs) > 1 else ''
    return '\n\n'.join([
        provenance(rec, key, up) + f' numba {d.get("numba")}, threads: {d["threads"]}.' + note,
        table(['frames', 'depth maps', 'configuration', 'rays', 'wall (s)', 'CPU (s)', 'peak RSS (GiB)',
               'OctoMap, static rays only (s)', 'default / this'], rows)])


def _kernel_name(r):
    if r['kernel'] == 'count_ray_traversals':
        return (r['kernel'] + (f', band {r["band_abs_m"]:g} m + {r["band_rel"]:.0%}' if r['band_abs_m'] else '')
                + (f', sub-voxel test {r["sub_div"]}^3' if r.get('sub_div') else ''))
    if r['kernel'] == 'walk_only':  # bench_raycast --walk-only: the plain path's walk loop, states set up before
        return ('plain walk loop alone, numba (`_walk_free`)' if r['walk'] == 'numba'
                else 'plain walk loop alone, C (`benchmarks/c/dda_walk.c`, gcc -O3 -march=native)')
    if r['kernel'] == 'camera_visibility':
        g = ' x '.join(str(v) for v in r['grid'])
        return (f'camera_visibility {g}, {r["cameras"]} cams {r["image_hw"][1]} x {r["image_hw"][0]} '
                f'({pct(r["visible_share"], 1)} % visible)')
    return f'cast_first_hit {r["rays"]:,} rays, {r["origins"]} origins ({pct(r["hit_share"], 0)} % hit)'


def block_bench_raycast(res, up=''):
    rec = res.get('bench_raycast')
    if rec is None:
        return missing('bench_raycast', 'python benchmarks/bench_raycast.py')
    d = rec['data']
    parts = [provenance(rec, 'bench_raycast', up) + f' numba {d.get("numba")}; best of {d["repeat"]} calls.']
    if d.get('rows'):
        rows = []
        for r in d['rows']:
            steps = r.get('steps')
            rays = r.get('rays') if r['kernel'] != 'camera_visibility' else None
            rows.append([_kernel_name(r), r['threads'], num(r['wall_s'], 3), num(r['cpu_s'], 3),
                         mega(rays / r['cpu_s']) if rays else '', mega(steps / r['cpu_s'], 0) if steps else '',
                         f'{steps / r["rays"]:.0f}' if steps else '',
                         f'{r["speedup_median"]:.2f}x' if r.get('speedup_median') else ''])
        parts.append(f'Ray counting: {d["frames"]} frames, {d["rays"] / 1e6:.2f} M rays into a '
                     f'{" x ".join(str(v) for v in d["grid"])} grid. Speed-up: per round, the wall time on one thread '
                     'over the time on the row\'s threads, the thread counts taking turns round by round; the '
                     'median over the rounds (rows written before the rounds took turns have none).')
        parts.append(table(['kernel', 'threads', 'wall (s)', 'CPU (s)', 'rays / CPU-s', 'voxel steps / CPU-s',
                            'steps / ray', 'speed-up over 1 thread'], rows))
    if d.get('label_frames'):
        rows = [[f'camera_visibility, {r["frames"]} label frames', r['threads'], num(r['wall_s_per_frame'], 3),
                 num(r['cpu_s_per_frame'], 3), pct(r['visible_share'], 1)] for r in d['label_frames']]
        parts.append(table(['kernel', 'threads', 'wall (s / frame)', 'CPU (s / frame)', 'visible (%)'], rows))
    return '\n\n'.join(parts)


def block_bench_rayiou(res, up=''):
    rec = res.get('bench_rayiou')
    if rec is None:
        return missing('bench_rayiou', 'python benchmarks/bench_rayiou.py')
    d = rec['data']
    rows = [[r['threads'], num(r['s_per_frame'], 3), mega(r['rays_per_s']), f'{100 * r["cast_share"]:.0f} %']
            for r in d['rows']]
    return '\n\n'.join([
        provenance(rec, 'bench_rayiou', up) + f' numba {d.get("numba")}; mean of {d["repeats"]} frames per row.',
        f'Frame: {d["frame"]}; {d["origins"]} origins x {d["directions"]:,} directions, '
        f'{d["rays_per_frame"]:,} rays cast per frame (prediction and GT).',
        table(['numba threads', 's / frame', 'rays / s (end to end)', 'share in `cast_first_hit`'], rows)])


def block_bench_octomap(res, up=''):
    rec = res.get('bench_octomap')
    if rec is None:
        return missing('bench_octomap', 'python benchmarks/bench_octomap.py')
    d = rec['data']
    rows = [[r['implementation'], r['threads'] if r['threads'] is not None else '-', mega(r['rays_per_s'], 3),
             mega(r['rays_per_cpu_s'], 3), f'{r["speedup_wall"]:.1f} x', f'{r["speedup_cpu"]:.1f} x']
            for r in d['rows']]
    return '\n\n'.join([
        provenance(rec, 'bench_octomap', up) + f' pyoctomap {d.get("pyoctomap")}.',
        f'{d["scans"]} scans x {d["rays_per_scan"]:,} rays, {d["resolution_m"]} m voxels; voxel sets equal '
        f'(occupied == hits, free == passes without hits): {"yes" if d["voxel_sets_equal"] else "**no**"}.',
        table(['implementation', 'threads', 'rays / s (wall)', 'rays / CPU-s', 'speed-up (wall)',
               'speed-up (CPU)'], rows)])


def size(n):
    """Bytes as KiB / MiB / GiB with three significant figures."""
    for unit, scale in (('GiB', 2**30), ('MiB', 2**20), ('KiB', 2**10)):
        if n >= scale:
            v = n / scale
            return f'{v:.{2 if v < 10 else 1 if v < 100 else 0}f} {unit}'
    return f'{n} B'


def block_bench_disk(res, up=''):
    rec = res.get('bench_disk')
    if rec is None:
        return missing('bench_disk', 'python benchmarks/bench_disk.py')
    d = rec['data']
    rows = [[r['item'], size(r['bytes_per_file']), size(r['bytes_per_scene']), size(r['bytes_total'])]
            for r in d['rows']]
    return '\n\n'.join([
        provenance(rec, 'bench_disk', up),
        f'Sizes of files written by the package\'s own writers, times {d["images_per_scene"]} images '
        f'({d["cameras"]} cameras x {d["keyframes_per_scene"]} keyframes) or {d["keyframes_per_scene"]} label '
        f'files per scene, and {d["scenes"]} scenes.',
        table(['item', 'per file', 'per scene', f'{d["scenes"]} scenes'], rows)])


def block_bench_foundation(res, up='', name='bench_foundation', command='python benchmarks/bench_foundation.py'):
    """GroundedSAM images/s: image features once per image vs the per-prompt protocol, and agreement."""
    rec = res.get(name)
    if rec is None:
        return missing(name, command)
    d = rec['data']
    s = d['summary']
    dev = d['device'] if d['device'] == 'cpu' else f'{d["device"]} ({d["device_name"]})'
    rows = [['per-prompt protocol (`--reference-protocol`)', f'{s["images_per_s_reference"]:.4f}',
             f'{1 / s["images_per_s_reference"]:.2f}', '1.00 x'],
            ['image features once per image (default)', f'{s["images_per_s_shared"]:.4f}',
             f'{1 / s["images_per_s_shared"]:.2f}', f'{s["speedup"]:.2f} x']]
    parts = [provenance(rec, name, up),
             f'Grounding DINO {d["grounding_dino"]} + SAM {d["sam"]}, real architectures with random weights; '
             f'{d["image_hw"][1]}x{d["image_hw"][0]} images (Grounding DINO input {d["gd_input_hw"][1]}x'
             f'{d["gd_input_hw"][0]}), semantic maps {d["map_hw"][1]}x{d["map_hw"][0]}; {d["prompts"]} prompts '
             f'as `"QUERY . sky ."` in batches of {d["prompt_batch"]}; device {dev}, {d["torch_threads"]} torch '
             f'threads; {d["images"]} timed image(s) per path after {d["warmup"]} untimed.',
             table(['path', 'images / s', 's / image', 'speed-up'], rows),
             (f'Grounding DINO alone (its part of each image, timed apart): {s["gd_s_reference"]:.2f} s with the '
              f'per-prompt protocol, {s["gd_s_shared"]:.2f} s shared, {s["gd_speedup"]:.2f} x. '
              if 'gd_speedup' in s else '') +
             f'Per image: shared image features {s["image_features_s"]:.2f} s, text-dependent rest '
             f'{s["text_part_s_per_prompt"]:.2f} s per prompt, ' + _sam_part(s, d) + ' Agreement: same kept '
             f'boxes and classes on every image: {"yes" if s["all_same_kept_boxes"] else "**no**"}; largest score '
             f'difference {s["max_score_diff"]:.2g}; semantic-map pixels differing: {s["label_pixels_differing"]}.']
    if s.get('variants'):  # --precision / --compile: the shared path under other settings
        kept32 = sum(r['kept_shared'] for r in d['rows']) / len(d['rows'])
        parts.append(table(['shared path', 'images / s', 'vs float32 shared', f'kept boxes (float32: {kept32:.0f})',
                            'same kept boxes', 'semantic-map pixels differing'],
                           [[v['precision'] + (f', compiled ({v["compile_backend"]})' if v['compile_backend'] else ''),
                             f'{v["images_per_s"]:.4f}', f'{v["speedup_over_fp32_shared"]:.2f} x',
                             f'{sum(r["variants"][j]["kept"] for r in d["rows"]) / len(d["rows"]):.0f}',
                             'yes' if v['all_same_kept_boxes'] else 'no',
                             f'{100 * v["label_pixel_share_differing"]:.2f} %']
                            for j, v in enumerate(s['variants'])]))
    pr = s.get('projected_full_vocabulary')
    if pr:
        parts.append(f'Projected for all {pr["prompts"]} prompts of the vocabulary from the parts measured above '
                     f'(a projection, not a run): per-prompt protocol {pr["reference_s"]:.1f} s, shared '
                     f'{pr["shared_s"]:.1f} s per image, {pr["speedup"]:.2f} x'
                     + (f' (Grounding DINO alone {pr["gd_speedup"]:.2f} x).' if 'gd_speedup' in pr else '.'))
    ma = d.get('mapanything') or {}
    if ma.get('skipped'):
        parts.append(f'MapAnything windows: not measured: {ma["skipped"]}.')
    elif ma.get('rows'):
        parts.append(table(['MapAnything window', 'images / s'],
                           [[r['window'], f'{r["images_per_s"]:.3f}'] for r in ma['rows']]))
    return '\n\n'.join(parts)


def _sam_part(s, d):
    """SAM's time per image in both paths (older results files: one figure for both)."""
    kept = sum(r['kept_ref'] for r in d['rows']) / len(d['rows'])
    if 'sam_s_shared' not in s:
        return f'SAM {s["sam_s"]:.2f} s for {kept:.0f} kept boxes.'
    return (f'SAM {s["sam_s_reference"]:.2f} s with the whole decoder per chunk of boxes, {s["sam_s_shared"]:.2f} s '
            f'batched ({s["sam_speedup"]:.2f} x) for {kept:.0f} kept boxes, of which the image embedding '
            f'{s["sam_embedding_s"]:.2f} s (per box {s["sam_box_s_reference"]:.3f} -> {s["sam_box_s_shared"]:.3f} s).')


COST_SOURCES = ('bench_foundation', 'bench_engine', 'bench_disk')


def block_cost_model(res, up=''):
    """docs/label_generation.md's cost table for nuScenes trainval and the 8-GPU Ray wall time, computed by
    ``shelfocc.runs.cost_model`` from the three results files (``python tools/cost_model.py`` prints it)."""
    lacking = [k for k in COST_SOURCES if k not in res]
    if lacking:
        return missing(lacking[0], f'python benchmarks/{lacking[0]}.py')
    from shelfocc.runs.cost_model import cost_markdown
    try:
        return cost_markdown({k: res[k] for k in COST_SOURCES}, up=up)
    except ValueError as e:
        return f'_Not computed: {e}._'


QUALITY_VARIANTS = ('full', 'no_temporal', 'no_dynamic', 'no_conf_filter', 'no_calibration', 'no_ground_snap',
                    'no_front_test', 'no_subvoxel', 'no_dynamic_rays', 'motion_split', 'motion_tracking',
                    'literal_rule', 'naive')


def _class_means(v: dict) -> tuple:
    """``(mean IoU over the dynamic classes present, over the static ones)`` of a variant's ``iou_15``."""
    from shelfocc.core.classes import DYNAMIC_CLASSES
    dyn = [x for c, x in v['iou_15'].items() if c in DYNAMIC_CLASSES and x is not None]
    st = [x for c, x in v['iou_15'].items() if c not in DYNAMIC_CLASSES and x is not None]
    return (sum(dyn) / len(dyn) if dyn else None), (sum(st) / len(st) if st else None)


#: the opt-in dynamic-object variants the motion table compares with full
MOTION_VARIANTS = ('motion_split', 'motion_tracking')


def _motion_rows(d: dict) -> tuple[list, list]:
    """Per case: each of :data:`MOTION_VARIANTS` present and full, on the dynamic classes (and the gain over full),
    the static ones and dyn-in-free. Returns ``(variant names, rows)``."""
    names = [v for v in MOTION_VARIANTS if any(v in c['variants'] for c in d['cases'].values())]
    rows = []
    for case, c in d['cases'].items():
        vs = c['variants']
        if 'full' not in vs or not all(v in vs for v in names):
            continue
        od, os_ = _class_means(vs['full'])
        means = [_class_means(vs[v]) for v in names]
        dyn = ' / '.join(pct(m[0], 1) for m in means) + f' / {pct(od, 1)}'
        gain = ' / '.join(f'{100 * (m[0] - od):+.1f}' if m[0] is not None and od is not None else '' for m in means)
        st = ' / '.join(pct(m[1], 1) for m in means) + f' / {pct(os_, 1)}'
        free = ' / '.join(pct(vs[v]['dyn_in_free'], 1) for v in names) + f' / {pct(vs["full"]["dyn_in_free"], 1)}'
        rows.append([case, dyn, gain, st, free])
    return (names, rows) if names else ([], [])


def _quality_rows(d: dict, ref: dict | None = None) -> tuple[list, list]:
    """``(head, rows)`` of a suite's results: per case mIoU15 / IoU of every variant, full's occupied precision /
    recall and margin over naive; with ``ref`` (another suite run's data) full's figures there for the same case."""
    names = [v for v in QUALITY_VARIANTS if any(v in c['variants'] for c in d['cases'].values())]
    rows = []
    for case, c in d['cases'].items():
        vs = c['variants']
        row = [case] + [f'{pct(vs[v]["miou_15"], 1)} / {pct(vs[v]["iou"], 1)}' if v in vs else '' for v in names]
        if 'full' in vs:
            f = vs['full']
            row.append(f'{pct(f["occ_precision"], 1)} / {pct(f["occ_recall"], 1)}')
            if 'naive' in vs:
                n = vs['naive']
                row.append(f'{100 * (f["miou_15"] - n["miou_15"]):+.1f} / {100 * (f["iou"] - n["iou"]):+.1f}')
        if ref is not None:
            r = ref['cases'].get(case, {}).get('variants', {}).get('full')
            row.append('' if r is None else f'{pct(r["miou_15"], 1)} / {pct(r["iou"], 1)} / '
                                            f'{pct(r["occ_precision"], 1)} / {pct(r["occ_recall"], 1)}')
        rows.append(row)
    head = ['case (layout/profile)'] + [f'{v} mIoU15 / IoU' for v in names]
    head += ['full occ. precision / recall'] if 'full' in names else []
    head += ['full - naive'] if {'full', 'naive'} <= set(names) else []
    if ref is not None:
        head.append(f'full at {ref["map_hw"][0]}x{ref["map_hw"][1]}: mIoU15 / IoU / precision / recall')
    return head, rows


#: alternative runs of the 450x800 suite (results/bench_label_quality_450x800<suffix>.json, full only): what each
#: sets the dynamic point floor to
_FLOOR_RUNS = {'_floor_count': 'the same count at every map size', '_floor8': 'twice the default'}


def _same_base(alt: dict, main: dict) -> bool:
    """Whether an alternative run's engine configuration is the main run's but for its own overrides."""
    cfg = json.loads(json.dumps(alt['engine_config']))
    base = main['engine_config']
    for sec, kv in alt.get('engine_overrides', {}).items():
        for key in kv:
            if sec in base and key in base[sec]:
                cfg[sec][key] = base[sec][key]
    return cfg == base


def block_bench_label_quality_450x800(res, up=''):
    """The robustness suite at the pipeline's cache resolution, beside full's figures of the default suite run."""
    src = 'bench_label_quality_450x800'
    rec = res.get(src)
    if rec is None:
        return missing(src, 'python benchmarks/bench_label_quality.py --map-hw 450 800 --variants full naive '
                            '--results results/bench_label_quality_450x800.json')
    d = rec['data']
    ref = res.get('bench_label_quality')
    head, rows = _quality_rows(d, ref['data'] if ref is not None else None)
    parts = [provenance(rec, src, up),
             f'The same engine configuration (hash {d["engine_config_hash"]}) on {d["map_hw"][0]}x{d["map_hw"][1]} '
             f'maps ({d["frames"]} frames, {d["cameras"]} cameras), the noise profiles at the same angular size; the '
             f'last column is full on the same case of the default run above. Scores in %, over the GT camera mask.',
             table(head, rows)]
    alts = [(k, res[src + k]) for k in _FLOOR_RUNS if src + k in res]
    stale = [k for k, a in alts if not _same_base(a['data'], d)]
    if stale:  # made on another base configuration: no comparison with this one
        parts.append('Not compared here: ' + ', '.join(
            f'[`results/{src}{k}.json`]({up}results/{src}{k}.json) (the configuration of commit '
            f'{res[src + k]["commit"]}, hash {res[src + k]["data"]["engine_config_hash"]})' for k in stale)
            + ', run with their overrides on an earlier default than this table\'s; rerun them to compare.')
        alts = [(k, a) for k, a in alts if k not in stale]
    if alts:
        frows = []
        for case, c in d['cases'].items():
            runs = [c['variants'].get('full')] + [a['data']['cases'].get(case, {}).get('variants', {}).get('full')
                                                  for _, a in alts]
            if any(r is None for r in runs):
                continue
            best = max(r['miou_15'] for r in runs)
            frows.append([case] + [f'{pct(x["miou_15"], 1)} / {pct(x["iou"], 1)} / {pct(x["dyn_in_free"], 1)}'
                                   for x in runs] + [f'{100 * (best - runs[0]["miou_15"]):.1f}'])
        names = [f'full (hash {d["engine_config_hash"]})']
        for k, a in alts:
            over = ', '.join(f'{sec}.{key}={v}' for sec, kv in a['data']['engine_overrides'].items()
                             for key, v in kv.items())
            names.append(f'`{over}` (hash {a["data"]["engine_config_hash"]})')
            parts.append(provenance(a, src + k, up))
        parts += ['The dynamic point floor at this map size: the default (`dynamic.min_points` scaled by '
                  '`inputs.point_floor_reference_px`) against ' + ' and against '.join(_FLOOR_RUNS[k] for k, _ in alts)
                  + f', on the same cases. The last column is how far the default lies below the best of these '
                  f'{len(alts) + 1} runs on the case.',
                  table(['case'] + [f'{n} mIoU15 / IoU / dyn-in-free' for n in names] + ['default below best'],
                        frows)]
    return '\n\n'.join(parts)


def block_bench_label_quality(res, up=''):
    """The robustness suite: per case, mIoU15 / IoU of every variant and full's margin over naive."""
    rec = res.get('bench_label_quality')
    if rec is None:
        return missing('bench_label_quality', 'python benchmarks/bench_label_quality.py')
    d = rec['data']
    head, rows = _quality_rows(d)
    mnames, motion = _motion_rows(d)
    mhead = ' / '.join(mnames)
    return '\n\n'.join([
        provenance(rec, 'bench_label_quality', up),
        f'One engine configuration (hash {d["engine_config_hash"]}) on every case: {d["frames"]} frames, '
        f'{d["cameras"]} cameras, {d["map_hw"][0]}x{d["map_hw"][1]} maps; per-class IoU and dyn-in-free '
        f'shares are in the results file. Scores in %, over the GT camera mask.',
        table(head, rows)] + ([
        'The opt-in dynamic-object variants per case: the motion-aware split (`motion_split`) and the split with '
        'tracked accumulation of the moving objects (`motion_tracking`) against full (every dynamic-class object '
        'per frame, as in the paper): mean IoU over the dynamic classes present (and the gain over full), over '
        'the static classes, and the share of predicted dynamic-class voxels that are free in the GT '
        '(dyn-in-free).',
        table(['case', f'dynamic classes: {mhead} / full', f'gain: {mhead}', f'static classes: {mhead} / full',
               f'dyn-in-free: {mhead} / full'], motion)] if motion else []))


def block_bench_param_robustness(res, up=''):
    """Per noise-dependent engine parameter: the values tried, their synthetic means, the default's worst gap."""
    rec = res.get('bench_param_robustness')
    if rec is None:
        return missing('bench_param_robustness', 'python benchmarks/bench_param_robustness.py')
    d = rec['data']
    rows = []
    for key, s in d['params'].items():
        for v in s['values']:
            m = s['means'][v]
            real = ', '.join(f'{n} {pct(x, 1)}' for n, x in m['real_miou_15'].items())
            verdict = ''
            if v == s['default']:
                verdict = (f'{"robust" if s["robust"] else "not robust"}: worst gap {100 * s["worst_gap"]:.1f} '
                           f'on {s["worst_case"]}')
            rows.append([f'`{key}`', v + (' (default)' if v == s['default'] else ''), pct(m['miou_15'], 1),
                         pct(m['iou'], 1), real, verdict])
    return '\n\n'.join([
        provenance(rec, 'bench_param_robustness', up),
        f'The full configuration with one parameter changed, on every case of the robustness suite it ran '
        f'({len(d["profiles"])} profiles x layout(s) {", ".join(d["layouts"])}, {d["frames"]} frames, and the '
        f'real-geometry case). A default is robust when on every case it is the best value or within '
        f'{100 * d["tolerance"]:.0f} mIoU15 of it; the gap is the best value\'s mIoU15 minus the default\'s on '
        f'the case where it is largest. Scores in %.',
        table(['parameter', 'value', 'synthetic mean mIoU15', 'synthetic mean IoU', 'real mIoU15',
               'default'], rows)])


def block_bench_quality_estimate(res, up=''):
    """The GT-free quality estimate: how it ranks the suite's label sets against their true mIoU15."""
    rec = res.get('bench_quality_estimate')
    if rec is None:
        return missing('bench_quality_estimate', 'python benchmarks/bench_quality_estimate.py')
    d = rec['data']
    sp = d['spearman']
    n = sp['score']['sets']
    cases = len(sp['score']['per_case'])

    def rho(v):
        return 'n/a' if v is None else f'{v:+.2f}'
    layouts = list(sp['score'].get('per_layout', {}))
    rows = [[f'`{k}`' + (' (the estimate)' if k == 'score' else ''), rho(v['overall']), rho(v['mean_within_case'])]
            + ([' / '.join(rho(v['per_layout'].get(g)) for g in layouts)] if layouts else [])
            for k, v in sp.items()]
    head = ['estimate or component', 'Spearman over all sets', 'mean within a case']
    head += [f'within a layout ({" / ".join(layouts)})'] if layouts else []
    return '\n\n'.join([
        provenance(rec, 'bench_quality_estimate', up),
        f'Spearman rank correlation with the true mIoU15 over {n} label sets ({cases} cases of the robustness '
        f'suite x their variants), its mean within a case (the variants of one input ranked against each '
        f'other) and within a layout (one scene: all its profiles and variants ranked together). Components '
        f'where lower is better are ranked negated.',
        table(head, rows)])


def block_bench_faults(res, up=''):
    """The fault catalogue, kill -9 trials and full-disk sweep of benchmarks/bench_faults.py."""
    rec = res.get('bench_faults')
    if rec is None:
        return missing('bench_faults', 'python benchmarks/bench_faults.py')
    d = rec['data']
    c = d['catalogue']
    from shelfocc.robustness.faults import TARGETS
    flips: dict = {}                  # target -> [bit-flip cases, of them refused by name]
    for case in d.get('cases', []):
        # an earlier output (role redo) is not refused but done again: its exit code says nothing
        if case['damage'] == 'bit_flips' and getattr(TARGETS.get(case['target']), 'role', '') != 'redo':
            n = flips.setdefault(case['target'], [0, 0])
            n[0] += 1
            n[1] += case['rc'] not in (0, None)
    rows = [[f'`{t}`', f'`{v["tool"]}`', v['tried'], v['handled'], v['lost'], v['not_applicable'],
             '{1} of {0}'.format(*flips[t]) if t in flips else '-'] for t, v in c['per_target'].items()]
    parts = [
        provenance(rec, 'bench_faults', up),
        f'Fault catalogue (`shelfocc/robustness/faults.py`) on a tiny synthetic sequence ({d["scenes"]} scenes x '
        f'{d["frames"]} keyframes x {d["cameras"]} cameras): **{c["tried"]} cases tried, {c["handled"]} handled, '
        f'{c["lost"]} lost**, {c["not_applicable"]} not applicable (a mode-000 file that this process reads '
        f'anyway: it runs as root).',
        table(['file damaged', 'tool', 'tried', 'handled', 'lost', 'not applicable', 'bit flips detected'], rows),
        'Bit flips detected: runs that refused the bit-flipped file by name; the other bit-flip cases left a '
        'file that still reads as valid (a flip in a float\'s low bits, a zip or PNG field nobody checks) and '
        'count as handled when the run succeeded with valid output. `-` for the earlier outputs of a run '
        '(`out_labels`, `status`): a damaged one is done again, not refused, and the resume must give the '
        'reference labels.']
    kills = dict(d.get('kill_trials') or {})
    ray = kills.pop('ray', None)
    if kills:
        krows = [[f'`{k["tool"]}`', k['trials'], k['killed'], k['identical'], k['bytes_identical'],
                  ', '.join(f'{ph} {n}' for ph, n in sorted(k['phases'].items()))] for k in kills.values()]
        win = ', '.join(f'`{k["tool"]}` {k["window_s"][0]:.1f} to {k["window_s"][1]:.1f} s'
                        for k in kills.values() if k.get('window_s'))
        when = (f' (uniform over a timing run from its first status record to its end: {win})' if win else '')
        parts += [f'kill -9 at a random moment of a run{when}, then a resume, compared with an uninterrupted run '
                  '(label arrays, `meta.json` without its time stamp, the infos; the pipeline also its caches):',
                  table(['run', 'trials', 'killed mid-run', 'resumed identical', 'label files byte-identical',
                         'where the kills landed'], krows)]
    if ray:
        parts.append(f'Ray (`{ray["tool"]}`, 2 workers, 1 retry): in each of {ray["trials"]} runs the worker process '
                     f'running a scene was killed with SIGKILL ({ray["killed"]} killed); {ray["retried"]} runs '
                     f'replaced the worker and retried the scene, {ray["identical"]} ended with the output of an '
                     f'uninterrupted run.')
    e = d.get('enospc')
    if e:
        parts.append(f'Full disk (ENOSPC) from each of the {e["writes"]} writes of a label run on: '
                     f'{e["handled"]} of {e["tried"]} handled (an error naming the file, nothing half-written, '
                     f'the resume identical).')
    skipped = d.get('skipped_targets') or {}
    if skipped or d.get('ray'):
        notes = [f'`{t}`: {why}' for t, why in skipped.items()] + ([f'Ray: {d["ray"]}'] if d.get('ray') else [])
        parts.append('Not run here: ' + '; '.join(notes) + '.')
    return '\n\n'.join(parts)


def block_bench_rebin(res, up=''):
    rec = res.get('bench_rebin')
    if rec is None:
        return missing('bench_rebin', 'python benchmarks/bench_rebin.py')
    d = rec['data']
    rows, prev = [], None
    for r in d['rows']:
        rows.append([r['frames'], mega(r['points']), mega(r['binned_points'], 1), num(r['tile_s']), num(r['bin_s']),
                     num(r['per_frame_ms'], 1), num(r['untiled_scaled_s']),
                     '' if prev is None else num(r['bin_s'] / prev['bin_s'])])
        prev = r
    return '\n\n'.join([
        provenance(rec, 'bench_rebin', up) + f' Threads: {d["threads"]}; {d["density_per_m"]:.0f} static points per '
        f'metre of road, a frame every {d["step_m"]} m.',
        table(['frames', 'static points', 'binned (points x frames)', 'tiling (s)', 'binning (s)', 'per frame (ms)',
               'untiled, scaled from 3 frames (s)', 'binning / previous row'], rows)])


def block_bench_real_dynamic(res, up=''):
    rec = res.get('bench_real_dynamic')
    if rec is None:
        return missing('bench_real_dynamic', '`python benchmarks/bench_real_dynamic.py`')
    d = rec['data']
    fmt = [[num(x, 1) if isinstance(x, float) else ('n/a' if x is None else str(x)) for x in r]
           for r in d['table']['rows']]
    return '\n\n'.join([
        provenance(rec, 'bench_real_dynamic', up),
        'The annotated objects of the real-geometry keyframes: how far their boxes move in the global frame from '
        'their first to their last keyframe, how many are parked (`lidar_case.pin_parked_boxes`: less than 1 m '
        'in all, less than 0.5 m between two keyframes), and how many of the class\'s LiDAR points lie in a box '
        '(the GT moves them with it) or outside every box (the GT keeps them in their own keyframe).',
        table(d['boxes']['head'], [['' if x is None else str(x) for x in r] for r in d['boxes']['rows']]),
        'The engine on the real-geometry case as the suite builds it (`real`) and with every parked object at its '
        'mean pose in GT and input alike (`real_parked`); dynamic classes: mean IoU over those present; dyn FP one '
        'voxel off: the share of the visible voxels given a dynamic class the GT does not give them that touch a GT '
        'voxel of that class (a surface one voxel too thick, not an object in the wrong place). '
        '`motion_split_oracle` is the split with its decisions taken from the annotations '
        '(`robustness/motion_oracle.py`: an object is stationary when its points lie in a parked object\'s box). '
        'Scores in %.',
        table(d['table']['head'], fmt)] + _oracle_reading(d['table']))


def _oracle_reading(tab) -> list:
    """The sentence of the real-dynamic block on what the split's decisions and the fusion of the parked objects
    cost on each case, from the table's rows (none where the oracle rows are absent)."""
    col = tab['head'].index('mIoU15')
    by = {(r[0], r[1]): r[col] for r in tab['rows']}
    parts = []
    for case in dict.fromkeys(r[0] for r in tab['rows']):
        full, split, oracle = (by.get((case, v)) for v in ('full', 'motion_split', 'motion_split_oracle'))
        if None in (full, split, oracle):
            continue
        parts.append(f'`{case}` {oracle - split:+.1f} from the split\'s decisions to the annotations\', '
                     f'{oracle - full:+.1f} from the per-frame handling (full) to the oracle')
    if not parts:
        return []
    return ['mIoU15 of the oracle against the split and against full, per case: ' + '; '.join(parts) + '.']


BLOCKS = {
    'demo': block_demo,
    'train_demo': block_train_demo,
    'train_demo-summary': block_train_demo_summary,
    'train_bench': block_train_bench,
    'train_bench_12e': block_train_bench_iterations,
    'bench_engine': block_bench_engine,
    'bench_engine_opt_in': lambda res, up='': block_bench_engine(
        res, up, 'bench_engine_opt_in', 'python benchmarks/bench_engine.py --cases 40x225x400 --opt-in '
        '--baseline-rev 3facb69 3316460 --results results/bench_engine_opt_in.json'),
    'bench_rebin': block_bench_rebin,
    'bench_raycast': block_bench_raycast,
    'bench_rayiou': block_bench_rayiou,
    'bench_octomap': block_bench_octomap,
    'bench_disk': block_bench_disk,
    'bench_foundation': block_bench_foundation,
    'bench_foundation_precision': lambda res, up='': block_bench_foundation(
        res, up, 'bench_foundation_precision', 'python benchmarks/bench_foundation.py --images 1 --warmup 0 '
        '--prompts 1 --precision bf16 fp16 --results results/bench_foundation_precision.json'),
    'bench_foundation_swinb_vith': lambda res, up='': block_bench_foundation(
        res, up, 'bench_foundation_swinb_vith', 'python benchmarks/bench_foundation.py --gd swin-b --sam vit-h '
        '--results results/bench_foundation_swinb_vith.json'),
    'bench_foundation-cost_model': block_cost_model,
    'bench_faults': block_bench_faults,
    'bench_label_quality': block_bench_label_quality,
    'bench_label_quality_450x800': block_bench_label_quality_450x800,
    'bench_param_robustness': block_bench_param_robustness,
    'bench_quality_estimate': block_bench_quality_estimate,
    'setup': block_setup,
    'bench_real_dynamic': block_bench_real_dynamic,
}


def block_generic(name):
    """Renderer for a results file without its own block function: its ``data['table']``
    (``{'head': [...], 'rows': [[...], ...]}``, cells already formatted) under the provenance line."""
    def render(res, up=''):
        rec = res.get(name)
        if rec is None:
            return missing(name, f'the command that writes results/{name}.json')
        t = rec['data']['table']
        return '\n\n'.join([provenance(rec, name, up), table(t['head'], t['rows'])])
    return render


def renderer(name, results):
    """The block function of ``name``: from :data:`BLOCKS`, else the generic table of a results file
    ``results/<name>.json`` whose data has a ``table``; ``KeyError`` otherwise."""
    if name in BLOCKS:
        return BLOCKS[name]
    rec = results.get(name)
    if rec is not None and isinstance(rec.get('data'), dict) and 'table' in rec['data']:
        return block_generic(name)
    raise KeyError(f'unknown results block {name!r} (known: {sorted(BLOCKS)}, or a results file with a '
                   f'data.table)')


def render_text(text, results, path='README.md'):
    """``text`` with every results block re-rendered; unknown block names raise ``KeyError``."""
    up = '../' * path.count('/')       # from the README's folder to the repository root

    def sub(m):
        return m.group(1) + renderer(m.group(2), results)(results, up).rstrip('\n') + '\n' + m.group(4)
    return BLOCK.sub(sub, text)


def block_names(text):
    return [m.group(2) for m in BLOCK.finditer(text)]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--check', action='store_true', help='change nothing; exit 1 if a README is stale')
    args = p.parse_args(argv)
    results = load_all()
    stale = []
    for rel in readme_files():
        path = os.path.join(REPO, rel)
        with open(path) as f:
            text = f.read()
        new = render_text(text, results, rel)
        if new != text:
            stale.append(rel)
            if not args.check:
                with open(path, 'w') as f:
                    f.write(new)
    verb = 'stale' if args.check else 'updated'
    print(f'{verb}: {", ".join(stale)}' if stale else 'READMEs up to date with results/')
    return 1 if args.check and stale else 0


if __name__ == '__main__':
    sys.exit(main())
