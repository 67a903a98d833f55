#!/usr/bin/env python
"""Does the GT-free label-quality estimate rank label sets as the true mIoU15 does? (issue 8 part 4)

Runs :func:`shelfocc.labelgen.quality.estimate_label_quality` (caches only, no GT) over the
robustness suite's cached label sets (``<work-dir>/labels/<case>-<hash>/<variant>-<config hash>``,
written by benchmarks/bench_label_quality.py; every set found, or those matching --cases /
--variants), takes each set's true mIoU15 from results/bench_label_quality.json (only where the
config hash of the row matches the folder), prints one table (case, variant, true mIoU15, estimate
score and components) and the Spearman rank correlation of score and true mIoU15 over all sets
and within each case, and writes JSON through shelfocc.results.

    python benchmarks/bench_quality_estimate.py
    python benchmarks/bench_quality_estimate.py --cases default/default real/ --json ''
    python benchmarks/bench_quality_estimate.py --sweep      # also the ranking under other tolerances
"""
import argparse
import dataclasses
import logging
import os
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMPONENTS = ('voxel_iou', 'voxel_precision', 'voxel_recall', 'ray_miou15', 'geo_agreement',
              'depth_agreement', 'semantic_agreement', 'free_space_violation', 'miss_rate')
#: alternative parameter sets of --sweep (robustness of the ranking to the a-priori choices)
SWEEP = {
    'tol_rel=0.03': dict(tol_rel=0.03),
    'tol_rel=0.10': dict(tol_rel=0.10),
    'tol_abs=0.4': dict(tol_abs=0.4),
    'offsets=+-1': dict(frame_offsets=(-1, 1)),
    'offsets=+-3': dict(frame_offsets=(-3, 3)),
    'weighting=pixel': dict(weighting='pixel'),
    'grazing_max_rel=0': dict(grazing_max_rel=0.0),
    'subvoxel_div=0': dict(subvoxel_div=0),
    'dynamic=all': dict(dynamic='all'),
    'dynamic=own_frame': dict(dynamic='own_frame'),
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--work-dir', default=os.path.join(REPO, 'work_dirs', 'bench_label_quality'))
    p.add_argument('--truth', default=os.path.join(REPO, 'results', 'bench_label_quality.json'),
                   help='results of benchmarks/bench_label_quality.py (true mIoU15 per case x variant)')
    p.add_argument('--cases', nargs='+', default=None, help='only cases whose name starts with one of these')
    p.add_argument('--variants', nargs='+', default=None, help='only these variants')
    p.add_argument('--all', action='store_true',
                   help='also sets without a true score (config hash not in --truth)')
    p.add_argument('--stride', type=int, default=None, help='pixel stride (default: QualityConfig)')
    p.add_argument('--sweep', nargs='*', default=None, metavar='NAME',
                   help='also rank under the alternative parameters of SWEEP (the named entries; none named: all)')
    from shelfocc.results import add_arguments
    add_arguments(p, 'bench_quality_estimate')
    return p.parse_args(argv)


def rankdata(x):
    """Ranks 1..n, ties averaged."""
    x = np.asarray(x, dtype=np.float64)
    order = np.argsort(x, kind='mergesort')
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        sel = x == v
        if sel.sum() > 1:
            ranks[sel] = ranks[sel].mean()
    return ranks


def spearman(a, b):
    """Spearman rank correlation of two sequences (None below 3 pairs or for a constant one)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return None
    ra, rb = rankdata(a[ok]), rankdata(b[ok])
    if ra.std() == 0 or rb.std() == 0:
        return None
    return float(np.corrcoef(ra, rb)[0, 1])


def find_label_sets(work_dir, truth, cases=None, variants=None, with_untrue=False):
    """``[(case, variant, folder, true mIoU15 or None)]`` of the suite's cached label sets."""
    from shelfocc.fileio import load_json
    root = os.path.join(work_dir, 'labels')
    if not os.path.isdir(root):
        raise FileNotFoundError(f'{root}: no label sets (run benchmarks/bench_label_quality.py first)')
    true_cases = truth.get('data', {}).get('cases', {}) if truth else {}
    out = []
    for cdir in sorted(os.listdir(root)):
        case = cdir.rsplit('-', 1)[0].replace('__', '/')
        if cases and not any(case.startswith(c) for c in cases):
            continue
        for vdir in sorted(os.listdir(os.path.join(root, cdir))):
            folder = os.path.join(root, cdir, vdir)
            if not os.path.isfile(os.path.join(folder, 'meta.json')):
                continue
            variant, chash = vdir.rsplit('-', 1)
            if variants and variant not in variants:
                continue
            row = true_cases.get(case, {}).get('variants', {}).get(variant)
            true = row['miou_15'] if row and row.get('config_hash') == chash else None
            if true is None and not with_untrue:
                continue
            out.append((case, variant, folder, true, load_json(os.path.join(folder, 'meta.json'))['inputs']))
    return out


def run(sets, cfg, log=print):
    """Estimate every set; ``[{case, variant, true_miou_15, score, components..., seconds}]``."""
    from shelfocc.fileio import InputError
    from shelfocc.labelgen.quality import estimate_label_quality
    cache, rows = {}, []
    for case, variant, folder, true, inp in sets:
        if cache and not any(k[0] == os.path.abspath(inp['depth_root']) for k in cache):
            cache.clear()  # a new case: the views of the previous one are not needed any more
        t0 = time.perf_counter()
        try:
            r = estimate_label_quality(inp['data_root'], inp['info_file'], inp['depth_root'], inp['semantic_root'],
                                       folder, cfg=cfg, views_cache=cache)
        except InputError as e:  # a set being rewritten by a concurrent suite run
            if log:
                log(f'  {case:28s} {variant:15s} skipped: {e}')
            continue
        row = dict(case=case, variant=variant, true_miou_15=true, score=r['score'],
                   **{k: r[k] for k in COMPONENTS}, seconds=round(time.perf_counter() - t0, 2))
        rows.append(row)
        if log:
            log(f'  {case:28s} {variant:15s} true {_pct(true)}  score {_pct(r["score"])}  '
                f'({row["seconds"]:.1f} s)')
    return rows


def correlations(rows, key='score'):
    """Spearman of ``key`` vs true mIoU15: overall, per case and per layout (one scene: every profile and
    variant of it; a case is ``<layout>/<profile>``)."""
    have = [r for r in rows if r['true_miou_15'] is not None and r[key] is not None]

    def within(group_of):
        out = {}
        for g in dict.fromkeys(group_of(r) for r in have):
            sel = [r for r in have if group_of(r) == g]
            out[g] = spearman([r[key] for r in sel], [r['true_miou_15'] for r in sel])
        return out
    per_case = within(lambda r: r['case'])
    vals = [v for v in per_case.values() if v is not None]
    return dict(overall=spearman([r[key] for r in have], [r['true_miou_15'] for r in have]),
                per_case=per_case, mean_within_case=float(np.mean(vals)) if vals else None,
                per_layout=within(lambda r: r['case'].split('/')[0]), sets=len(have))


def _pct(v):
    return '  n/a' if v is None else f'{100 * v:5.1f}'


def format_table(rows, corr):
    head = ['case', 'variant', 'true mIoU15', 'score'] + list(COMPONENTS)
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        lines.append('| ' + ' | '.join([r['case'], r['variant'], _pct(r['true_miou_15']), _pct(r['score'])]
                                       + [_pct(r[k]) for k in COMPONENTS]) + ' |')
    lines += ['', f'Spearman(score, true mIoU15) over {corr["overall_sets"]} label sets: '
              f'**{_rho(corr["score"]["overall"])}**; mean within a case {_rho(corr["score"]["mean_within_case"])}',
              '', 'Spearman(score, true mIoU15) within a layout: '
              + ', '.join(f'{g} {_rho(v)}' for g, v in corr['score']['per_layout'].items()),
              '', '| case | Spearman within the case |', '|---|---|']
    lines += [f'| {c} | {_rho(v)} |' for c, v in corr['score']['per_case'].items()]
    lines += ['', '| estimate | Spearman overall | mean within case |', '|---|---|---|']
    lines += [f'| {k} | {_rho(v["overall"])} | {_rho(v["mean_within_case"])} |' for k, v in corr.items()
              if isinstance(v, dict)]
    return '\n'.join(lines)


def _rho(v):
    return 'n/a' if v is None else f'{v:+.3f}'


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    from shelfocc.fileio import load_json
    from shelfocc.labelgen.quality import QualityConfig
    truth = load_json(args.truth) if os.path.isfile(args.truth) else None
    sets = find_label_sets(os.path.abspath(args.work_dir), truth, args.cases, args.variants, args.all)
    if not sets:
        print('error: no label sets found', file=sys.stderr)
        return 2
    cfg = QualityConfig() if args.stride is None else QualityConfig(stride=args.stride)
    from shelfocc.results import Recorder
    recorder = Recorder(args, argv)           # the machine, its load and the date at the start
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    print(f'[1/2] estimate over {len(sets)} label sets ({cfg})')
    rows = run(sets, cfg)
    corr = {k: correlations(rows, k) for k in ('score',) + COMPONENTS}
    for k in ('free_space_violation', 'miss_rate'):  # lower is better: rank the negation
        neg = [dict(r, **{k: None if r[k] is None else -r[k]}) for r in rows]
        corr[k] = correlations(neg, k)
    corr['overall_sets'] = corr['score']['sets']
    sweep = {}
    if args.sweep is not None:
        unknown = sorted(set(args.sweep) - set(SWEEP))
        if unknown:
            raise SystemExit(f'--sweep: unknown entries {unknown}; known: {sorted(SWEEP)}')
        print('[1b] sweep')
        for name, over in SWEEP.items():
            if args.sweep and name not in args.sweep:
                continue
            srows = run(sets, dataclasses.replace(cfg, **over), log=None)
            c = correlations(srows)
            sweep[name] = dict(overrides=over, overall=c['overall'], mean_within_case=c['mean_within_case'],
                               per_case=c['per_case'])
            print(f'  {name:18s} Spearman overall {_rho(c["overall"])}  mean within case {_rho(c["mean_within_case"])}')
    print('[2/2] results')
    print(format_table(rows, corr))
    secs = time.perf_counter() - t0
    load1 = os.getloadavg()
    note = (f'{secs / 60:.1f} min wall for {len(rows)} label sets ({secs / len(rows):.1f} s each, views loaded once '
            f'per case); load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end ({os.cpu_count()} cores)')
    print(note)
    if not args.note:
        args.note = note
    recorder.save(dict(config=dataclasses.asdict(cfg), truth=os.path.relpath(os.path.abspath(args.truth), REPO),
                       rows=rows, spearman={k: v for k, v in corr.items() if isinstance(v, dict)}, sweep=sweep))
    return 0


if __name__ == '__main__':
    sys.exit(main())
