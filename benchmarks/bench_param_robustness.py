#!/usr/bin/env python
"""Are the engine's noise-dependent constants robust? (issue 8 part 2)

For each noise-dependent parameter of the label engine (the tolerance band, the thin-object pass
ratios, the static and dynamic point minimums, the dynamic label-border erosion and flying-pixel
threshold, the front test's distance, the calibration's iterations, the ground prior's reach), runs the full
configuration with the default value and with values on either side of it on every case of the
robustness suite (shelfocc.robustness.suite: every noise profile of the default layout (--layouts for
more), and the real-geometry case where ../shared/realdata is present), and reports per parameter
and value the mean mIoU15 and IoU over the synthetic cases and, per case, how far the default lies
below the best value. A default is **robust** when on every case it is the best value or within 1 mIoU15 of the best.

Label sets are cached in the suite's work dir (the same folders as benchmarks/bench_label_quality.py:
the default value's sets are the suite's own full sets), so a rerun re-scores only. Writes
results/bench_param_robustness.json for the default workload.

    python benchmarks/bench_param_robustness.py
    python benchmarks/bench_param_robustness.py --params conf_filter.min_points --profiles default clean
"""
import argparse
import copy
import logging
import os
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from shelfocc.results import Recorder, add_arguments  # noqa: E402

#: parameter -> (default, values tried); every value is a complete setting of that key
SWEEPS = {
    'conf_filter.band_rel': (0.04, (0.02, 0.04, 0.08)),
    'conf_filter.class_pass_ratio': ({'traffic_cone': 10.0, 'barrier': 3.0},
                                     ({'traffic_cone': 1.0, 'barrier': 1.0}, {'traffic_cone': 10.0, 'barrier': 3.0},
                                      {'traffic_cone': 30.0, 'barrier': 9.0})),
    'conf_filter.min_points': (8, (4, 8, 16)),
    'conf_filter.ground_min_points': (2, (1, 2, 4)),
    'conf_filter.subvoxel_div': (4, (0, 2, 4)),
    'conf_filter.front_voxels': (0.5, (0.25, 0.5, 1.0)),
    'dynamic.min_points': (2, (1, 2, 4)),
    'dynamic.erode_px': (0, (0, 1, 2)),
    'depth_edges.rel_threshold': (0.1, (0.05, 0.1, 0.2)),
    'calibration.iterations': (4, (2, 4, 8)),
    'calibration.min_cos': (0.25, (0.1, 0.25, 0.5)),
    'ground.max_offset': (0.8, (0.4, 0.8, 1.6)),
}
#: within this much mIoU15 of the best value on a case counts as robust there
TOLERANCE = 0.01


def nested(key: str, value: object) -> dict:
    out: dict = {}
    node = out
    parts = key.split('.')
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = copy.deepcopy(value)
    return out


def label(value: object) -> str:
    if isinstance(value, dict):
        return ', '.join(f'{k} {v:g}' for k, v in value.items())
    return f'{value:g}' if isinstance(value, float) else str(value)


def parse_args(argv=None):
    from shelfocc.robustness.suite import DEFAULT_FRAMES, DEFAULT_MAP_HW
    from shelfocc.synthetic.profiles import FM_PROFILES, LAYOUTS
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--params', nargs='+', default=list(SWEEPS), help=f'of {list(SWEEPS)}')
    p.add_argument('--profiles', nargs='+', default=list(FM_PROFILES))
    p.add_argument('--layouts', nargs='+', default=['default'],
                   help=f'of {list(LAYOUTS)} (default: the default layout; every profile, and the real case)')
    p.add_argument('--frames', type=int, default=DEFAULT_FRAMES)
    p.add_argument('--map-hw', type=int, nargs=2, default=list(DEFAULT_MAP_HW), metavar=('H', 'W'),
                   help='depth/semantic map size (profiles at the same angular size, as in bench_label_quality.py)')
    p.add_argument('--no-real', action='store_true', help='skip the real-geometry case')
    p.add_argument('--realdata', default=None)
    p.add_argument('--work-dir', default=os.path.join(REPO, 'work_dirs', 'bench_label_quality'))
    add_arguments(p, 'bench_param_robustness')
    return p.parse_args(argv)


def summarize(key: str, default: object, rows: dict) -> dict:
    """``rows``: value label -> suite results. Per value the synthetic means; per case the default's gap
    to the best value; the verdict."""
    cases = list(next(iter(rows.values()))['cases'])
    d_label = label(default)
    means, gaps, best_of = {}, {}, {}
    for v, res in rows.items():
        syn = [c['variants']['full'] for c in res['cases'].values() if c['kind'] == 'synthetic']
        means[v] = dict(miou_15=float(np.mean([r['miou_15'] for r in syn])),
                        iou=float(np.mean([r['iou'] for r in syn])),
                        real_miou_15={n: c['variants']['full']['miou_15'] for n, c in res['cases'].items()
                                      if c['kind'] == 'real'})
    for case in cases:
        scores = {v: rows[v]['cases'][case]['variants']['full']['miou_15'] for v in rows}
        best = max(scores, key=scores.get)
        best_of[case] = best
        gaps[case] = float(scores[best] - scores[d_label])
    worst = max(gaps, key=gaps.get)
    scores = {v: {case: rows[v]['cases'][case]['variants']['full']['miou_15'] for case in cases} for v in rows}
    return dict(key=key, default=d_label, values=list(rows), means=means, gap_to_best=gaps, best_value=best_of,
                worst_case=worst, worst_gap=gaps[worst], robust=bool(gaps[worst] <= TOLERANCE), miou_15=scores)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    from shelfocc.robustness.suite import run_suite
    from shelfocc.runs import run_labels
    unknown = [k for k in args.params if k not in SWEEPS]
    if unknown:
        print(f'error: unknown parameters {unknown}; known: {list(SWEEPS)}', file=sys.stderr)
        return 2
    recorder = Recorder(args, argv)
    t0 = time.perf_counter()
    out = {}
    for key in args.params:
        default, values = SWEEPS[key]
        rows = {}
        for value in values:
            print(f'{key} = {label(value)}', flush=True)
            rows[label(value)] = run_suite(os.path.abspath(args.work_dir), args.profiles, args.layouts, ['full'],
                                           frames=args.frames, map_hw=tuple(args.map_hw), real=not args.no_real,
                                           realdata=args.realdata,
                                           base_overrides=nested(key, value), label_fn=run_labels,
                                           log=lambda *a: None)
        out[key] = summarize(key, default, rows)
        s = out[key]
        for v in s['values']:
            m = s['means'][v]
            real = ' '.join(f'{n} {100 * x:.1f}' for n, x in m['real_miou_15'].items())
            print(f'  {v:32s}{" (default)" if v == s["default"] else "":10s} synthetic mean mIoU15 '
                  f'{100 * m["miou_15"]:5.1f} IoU {100 * m["iou"]:5.1f}  {real}')
        print(f'  default {"robust" if s["robust"] else "NOT robust"}: worst gap to the best value '
              f'{100 * s["worst_gap"]:.1f} mIoU15 on {s["worst_case"]} '
              f'(best there: {s["best_value"][s["worst_case"]]})',
              flush=True)
    secs = time.perf_counter() - t0
    note = f'{secs / 60:.1f} min wall ({os.cpu_count()} cores)'
    print(note)
    if not args.note:
        args.note = note
    recorder.save(dict(tolerance=TOLERANCE, profiles=args.profiles, layouts=args.layouts, frames=args.frames,
                       map_hw=list(args.map_hw), params=out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
