#!/usr/bin/env python
"""`make demo`: the label engine on the embedded synthetic sequence, full configuration vs ablations.

1. generates (or reuses) the synthetic sequence with the simulated foundation model in
   <out-dir>/synthetic (the data root of configs/_base_/datasets/shelfocc-synthetic.py);
2. runs the engine in the full configuration, the three ablations (--no-temporal, --no-dynamic,
   --no-conf-filter), the literal filter rule (no tolerance band) and a naive baseline. The full
   configuration goes to <out-dir>/synthetic/shelfocc, the label set the shipped training configs read
   (data_prefix.occ='shelfocc/gts'; make train-demo reuses it); the others to <out-dir>/labels/<variant>;
3. evaluates each against the synthetic Occ3D GT (official protocol over GT mask_camera) and
   counts dynamic-class voxels that land in GT-free space;
4. prints one comparison table and writes table.md, results.json and PNG renders to --out-dir;
5. writes the results file results/demo.json (command, machine, date, version and the scores,
   see shelfocc.results) and refreshes the README blocks rendered from it
   (tools/update_readmes.py). Only a run with the default arguments writes it (--out-dir aside):
   --results FILE keeps any other run, --no-results skips it.
"""
import argparse
import logging
import os
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def stale_labels(label_dir: str, chash: str) -> bool:
    """Whether the demo's own ``label_dir`` holds labels of another engine configuration (the defaults
    changed since it was written): the demo then replaces them rather than refusing, as a user's run does."""
    import json
    try:
        with open(os.path.join(label_dir, 'meta.json')) as f:
            old = json.load(f).get('config_hash')
    except (OSError, ValueError, AttributeError):
        return False
    if old is not None and old != chash:
        print(f'      {label_dir}: labels of configuration {old} replaced by {chash}', flush=True)
        return True
    return False


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out-dir', default='work_dirs/demo')
    p.add_argument('--frames', type=int, default=None, help='synthetic frames (default: the generator default)')
    p.add_argument('--synthetic-config', default=None, metavar='FILE',
                   help='generator config of the sequence (e.g. configs/synthetic/tiny.py for a smoke run; '
                        'default: the generator defaults)')
    p.add_argument('--variants', nargs='+', default=None, help='subset of variants to run')
    p.add_argument('--overwrite', action='store_true', help='regenerate the sequence and every label set')
    p.add_argument('--vis-frames', type=int, default=3, help='frames to render per variant')
    from shelfocc.results import add_arguments
    add_arguments(p, 'demo')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    from shelfocc.results import Recorder
    recorder = Recorder(args, argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')

    from shelfocc.core.classes import EVAL15_CLASSES
    from shelfocc.fileio import load_labels, write_bytes, write_json
    from shelfocc.labelgen.ablations import OPT_IN_VARIANTS, VARIANTS, dynamic_in_free_share
    from shelfocc.labelgen.config import build_config, config_hash
    from shelfocc.runs import label_file, run_labels
    from shelfocc.scoring import evaluate_label_dirs, find_label_files
    from shelfocc.vis.runner import visualize_label_dirs

    out = os.path.abspath(args.out_dir)
    seq = os.path.join(out, 'synthetic')
    t0 = time.perf_counter()
    cmd = [sys.executable, os.path.join(REPO, 'tools', 'make_synthetic.py'), '--out-dir', seq]
    if args.synthetic_config:
        cmd += ['--config', args.synthetic_config]
    if args.frames:
        cmd += ['--frames', str(args.frames)]
    if args.overwrite:
        cmd += ['--overwrite']
    if args.synthetic_config:           # a bad config is named here, in one line, before any work
        from shelfocc.fileio import InputError
        from shelfocc.synthetic import load_config
        try:
            load_config(args.synthetic_config)
        except InputError as e:
            print(f'error: {e}', file=sys.stderr)
            return 2
    print(f'[1/4] synthetic sequence -> {seq}', flush=True)
    rc = subprocess.run(cmd).returncode   # its own one-line error (naming the bad file) is on stderr
    if rc != 0:
        print(f'error: the synthetic sequence was not made (tools/make_synthetic.py exit {rc}; see above)',
              file=sys.stderr)
        return 2
    info_file = os.path.join(seq, 'infos', 'shelfocc_synthetic_infos.pkl')
    gt_root = os.path.join(seq, 'gts')
    t_gen = time.perf_counter() - t0

    names = args.variants or list(VARIANTS)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise SystemExit(f'unknown variants {unknown}; choose from {", ".join(VARIANTS)}')
    _rows, results = [], {}
    print(f'[2/4] label engine: {", ".join(names)}', flush=True)
    for name in names:
        desc, overrides = VARIANTS[name]
        dst = variant_dir(out, name)
        cfg = build_config(None, overrides)
        t1 = time.perf_counter()
        summary = run_labels(seq, info_file, os.path.join(seq, 'depth', 'sim'), os.path.join(seq, 'semantics', 'sim'),
                             dst, cfg, overwrite=args.overwrite or stale_labels(dst, config_hash(cfg)),
                             progress=False)
        if summary['failed']:
            raise SystemExit(f'variant {name} failed: {summary["failed"]}')
        secs, reused = engine_seconds(dst, time.perf_counter() - t1, summary)
        res = evaluate_label_dirs(os.path.join(dst, 'gts'), gt_root, progress=False)
        n_free = n_dyn = 0
        for key, gt_path in find_label_files(gt_root).items():
            scene, token = key
            pred = load_labels(label_file(dst, scene, token))['semantics']
            a, b = dynamic_in_free_share(pred, load_labels(gt_path)['semantics'])
            n_free, n_dyn = n_free + a, n_dyn + b
        res['dynamic_in_free'] = n_free / n_dyn if n_dyn else float('nan')
        res['seconds'] = secs
        res['description'] = desc
        results[name] = res
        how = 'reused, the time of the run that made them' if reused else 'made now'
        print(f'      {name:15s} {secs:6.1f} s ({how})  mIoU15 {100 * res["occ3d"]["miou_15"]:5.2f}  '
              f'-> {dst}', flush=True)

    print('[3/4] comparison', flush=True)
    table = format_table(results, EVAL15_CLASSES) + '\n\n' + table_key(results)
    print(table)
    full = results.get('full')
    verdict = ''
    if full is not None:
        worse = [n for n, r in results.items() if n != 'full' and n not in OPT_IN_VARIANTS and not (
            full['occ3d']['miou_15'] > r['occ3d']['miou_15'] and full['occ3d']['geo_iou'] > r['occ3d']['geo_iou'])]
        verdict = ('full configuration beats every ablation and the baseline on mIoU and IoU' if not worse else
                   f'full configuration does NOT beat: {", ".join(worse)}')
        for n in OPT_IN_VARIANTS:  # options off by default: how they compare, said beside the verdict
            if n in results:
                r = results[n]['occ3d']
                verdict += (f'; opt-in {n}: {100 * (r["miou_15"] - full["occ3d"]["miou_15"]):+.2f} mIoU15, '
                            f'{100 * (r["geo_iou"] - full["occ3d"]["geo_iou"]):+.2f} IoU against full')
        print(verdict)
    os.makedirs(out, exist_ok=True)
    write_bytes(os.path.join(out, 'table.md'), (table + '\n\n' + verdict + '\n').encode())
    write_json(os.path.join(out, 'results.json'), {'variants': results, 'verdict': verdict,
                                                   'generation_s': t_gen})
    print(f'[4/4] renders -> {out}/renders', flush=True)
    for name in names:
        visualize_label_dirs(os.path.join(variant_dir(out, name), 'gts'), os.path.join(out, 'renders', name),
                             gt_root=gt_root, max_frames=args.vis_frames, progress=False,
                             with_3d=(name == 'full'))
    total = time.perf_counter() - t0
    print(f'done in {total:.0f} s: {out}/table.md, results.json, renders/')
    if 'full' in names:
        print(f'labels the training configs read: {os.path.join(seq, FULL_LABELS, "gts")} (next: python '
              'tools/train.py configs/shelfocc/lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py)')
    recorder.save(results_data(results, t_gen, verdict, total_s=total))
    return 0


#: The full configuration's label set, under the synthetic data root: what the shipped training configs
#: read (configs/_base_/datasets/shelfocc-synthetic.py, data_prefix.occ = 'shelfocc/gts').
FULL_LABELS = 'shelfocc'
#: Beside each label set: the engine time of the run that made it (a rerun that finds the labels
#: complete reports that time, not its own few milliseconds of checking).
TIME_FILE = 'demo_engine_seconds.json'


def variant_dir(out: str, name: str) -> str:
    """Label folder of a variant: ``<out>/synthetic/shelfocc`` for ``full``, else ``<out>/labels/<name>``."""
    if name == 'full':
        return os.path.join(out, 'synthetic', FULL_LABELS)
    return os.path.join(out, 'labels', name)


def engine_seconds(dst: str, secs: float, summary: dict) -> tuple:
    """``(seconds, reused)``: this run's engine time when it made labels (recorded beside them), or
    the recorded time of the run that made them when every scene was found complete."""
    from shelfocc.fileio import load_json, write_json
    path = os.path.join(dst, TIME_FILE)
    if summary['skipped'] and not summary['finished']:
        # made by another tool (e.g. make train-demo) when no time was recorded: unknown
        return (float(load_json(path)['seconds']) if os.path.isfile(path) else float('nan')), True
    write_json(path, {'seconds': secs})
    return secs, False


def results_data(results, generation_s, verdict, total_s=None):
    """The ``data`` of results/demo.json from the per-variant results of :func:`main`."""
    variants = {}
    for name, r in results.items():
        o = r['occ3d']
        variants[name] = dict(
            description=r['description'], seconds=r['seconds'], num_frames=r['num_frames'],
            dynamic_in_free=r['dynamic_in_free'],
            occ3d={k: o[k] for k in ('miou_15', 'miou_17', 'geo_iou', 'geo_iou_15', 'iou', 'iou_15',
                                     'num_voxels')})
    return dict(variants=variants, order=list(results), verdict=verdict, generation_s=generation_s,
                total_s=total_s)


def format_table(results, classes):
    """The comparison table: one row per variant, full class names (see :func:`table_key`)."""
    pct = lambda v: ' n/a' if v is None or v != v else f'{100 * v:5.2f}'  # noqa: E731
    head = ['variant', 'mIoU15', 'mIoU17', 'IoU', 'dyn-in-free', 'engine s'] + list(classes)
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for name, r in results.items():
        o = r['occ3d']
        cells = [name, pct(o['miou_15']), pct(o['miou_17']), pct(o['geo_iou']), pct(r['dynamic_in_free']),
                 'n/a' if r['seconds'] != r['seconds'] else f'{r["seconds"]:.1f}']
        cells += [pct(o['iou_15'].get(c)) for c in classes]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def table_key(results):
    """What the columns and variant names of :func:`format_table` mean."""
    lines = ['Columns: scores in % against the synthetic GT over its mask_camera (Occ3D protocol); '
             'mIoU15 / mIoU17: mean IoU over the 15 classes of the ShelfOcc tables / all 17; IoU: '
             'geometric (occupied vs free); dyn-in-free: share of predicted dynamic-class voxels in '
             'GT-free space (lower is better); engine s: label-engine wall time of the variant (for '
             'labels reused from an earlier run, the time of that run); then the IoU of each class.',
             'Variants:']
    lines += [f'  {name:15s} {r["description"]}' for name, r in results.items()]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
