#!/usr/bin/env python
"""Where the labels lose on the simulated foundation model: each input swapped for the simulator's truth (issue 8).

On each synthetic case of the robustness suite (``shelfocc.robustness.suite``: a layout's sequence, its caches
re-simulated with a noise profile) the engine's full configuration labels the sequence five times:

* ``as simulated``: the profile's depth and semantics (the suite's ``full``);
* ``true scale``: the profile's depth with each image's scale error taken out (the image's depth divided by the
  median over its pixels of the simulated over the true depth; the other errors stay), the depth
  self-calibration off: what a perfect per-image calibration would give;
* ``true depth``: the clean profile's depth (the simulator's exact depth) with the profile's semantics;
* ``true semantics``: the profile's depth with the clean profile's semantics;
* ``both true``: the clean case itself.

The gaps say what each kind of error costs the labels: ``true scale`` against ``as simulated`` is what is left
to gain from the calibration, ``true depth`` what the rest of the depth error costs, ``true semantics`` what
the segmenter's errors cost (the table's last column: true scale - as simulated, true depth - true scale, true
semantics - as simulated). Prints the table (mIoU15 / IoU over the GT camera mask) and writes
results/bench_input_oracles.json (``--results``; see shelfocc.results). Sequences and caches are those of the
suite, cached under ``--work-dir``. The complement of :mod:`shelfocc.robustness.fm_ablation`, which turns one
corruption on at a time from the perfect caches: here one kind of error is taken out of a whole profile and the
others stay as they were drawn (re-simulating with ``scale_sigma=0`` instead would draw every other error anew).

    python benchmarks/bench_input_oracles.py                      # the default layout, every noisy profile
    python benchmarks/bench_input_oracles.py --layouts default dense_right_turn --profiles default harsh
"""
import argparse
import dataclasses
import glob
import hashlib
import os
import time

import numpy as np

from shelfocc.results import Recorder, add_arguments

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ORACLES = ('as simulated', 'true scale', 'true depth', 'true semantics', 'both true')


def parse_args(argv=None):
    from shelfocc.synthetic.profiles import FM_PROFILES, LAYOUTS
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--layouts', nargs='+', default=['default'], choices=list(LAYOUTS))
    p.add_argument('--profiles', nargs='+', default=[k for k in FM_PROFILES if k != 'clean'],
                   choices=[k for k in FM_PROFILES if k != 'clean'])
    p.add_argument('--frames', type=int, default=16)
    p.add_argument('--work-dir', default=os.path.join(REPO, 'work_dirs', 'bench_label_quality'),
                   help="the suite's cache (bench_label_quality.py's default): sequences and caches are shared")
    add_arguments(p, 'bench_input_oracles')
    return p.parse_args(argv)


def true_scale_depth(depth_root: str, gt_depth_root: str, out_root: str) -> str:
    """A copy of the depth caches under ``depth_root`` with each image's scale error divided out (written once,
    atomically per file): the median over the image's pixels valid in both of the cached over the true depth
    (``gt_depth_root``, same relative paths)."""
    from shelfocc.fileio.files import load_depth, save_depth
    done = os.path.join(out_root, 'done')
    if os.path.isfile(done):
        return out_root
    for path in sorted(glob.glob(os.path.join(depth_root, '**', '*.npz'), recursive=True)):
        rel = os.path.relpath(path, depth_root)
        true, _ = load_depth(os.path.join(gt_depth_root, rel))
        d, conf = load_depth(path)
        with np.errstate(invalid='ignore', divide='ignore'):
            ok = (true > 0) & np.isfinite(true) & np.isfinite(d) & (d > 0)
            scale = float(np.median(d[ok] / true[ok])) if ok.any() else 1.0
        save_depth(os.path.join(out_root, rel), d / scale, conf)
    open(done, 'w').close()
    return out_root


def main(argv=None):
    args = parse_args(argv)
    recorder = Recorder(args, argv)
    from shelfocc.labelgen.config import config_hash
    from shelfocc.robustness.suite import (
        engine_config,
        profile_caches,
        run_engine,
        score_labels,
        synthetic_cases,
        synthetic_sequence,
    )
    t0 = time.perf_counter()
    cfgs = {'on': engine_config('full'), 'off': engine_config('full', {'calibration': {'depth_scale': False}})}
    cases, rows = {}, []
    # (no ' / ' in the cells: a lone '/' reads as a machine-local path to shelfocc.results)
    head = ['case'] + [f'{o}: mIoU15 (IoU)' for o in ORACLES] + ['lost to the scale, the rest of the depth error, '
                                                                    'the semantics (mIoU15)']
    print('| ' + ' | '.join(head) + ' |')
    print('|---|' + '---|' * (len(head) - 1))
    for case in synthetic_cases(args.work_dir, args.layouts, args.profiles, args.frames, log=lambda *_: None):
        seed = synthetic_sequence(args.work_dir, case.layout, args.frames)[1].seed  # made already: no work
        clean_depth, clean_sem = profile_caches(case.data_root, seed, 'clean')
        inputs = {'as simulated': (case.depth_root, case.semantic_root, 'on'),
                  'true scale': (true_scale_depth(case.depth_root, clean_depth,
                                                  case.depth_root.rstrip('/') + '_true_scale'),
                                 case.semantic_root, 'off'),
                  'true depth': (clean_depth, case.semantic_root, 'on'),
                  'true semantics': (case.depth_root, clean_sem, 'on'),
                  'both true': (clean_depth, clean_sem, 'on')}
        scores = {}
        for name, (depth, sem, cal) in inputs.items():
            cfg = cfgs[cal]
            # keyed by the inputs and the config: a changed profile gets new labels, and the inputs two cases
            # share (every profile's 'both true') are labelled once
            key = hashlib.sha1('\n'.join(os.path.relpath(r, args.work_dir) for r in (depth, sem)).encode())
            out = os.path.join(args.work_dir, 'oracles', f'{case.layout}-{key.hexdigest()[:10]}-{config_hash(cfg)}')
            run_engine(dataclasses.replace(case, depth_root=depth, semantic_root=sem), cfg, out)
            s = score_labels(out, case.gt_root)
            scores[name] = {k: s[k] for k in ('miou_15', 'iou', 'occ_precision', 'occ_recall', 'dyn_in_free')}
        cases[case.name] = scores
        m = {o: 100 * scores[o]['miou_15'] for o in ORACLES}
        rows.append([case.name] + [f'{m[o]:.1f} ({100 * scores[o]["iou"]:.1f})' for o in ORACLES]
                    + [f'{m["true scale"] - m["as simulated"]:.1f}, {m["true depth"] - m["true scale"]:.1f}, '
                       f'{m["true semantics"] - m["as simulated"]:.1f}'])
        print('| ' + ' | '.join(rows[-1]) + ' |')
    print(f'{(time.perf_counter() - t0) / 60:.1f} min')
    recorder.save(dict(frames=args.frames, layouts=args.layouts, profiles=args.profiles, oracles=list(ORACLES),
                       engine_config_hash=config_hash(cfgs['on']), cases=cases, table=dict(head=head, rows=rows)))


if __name__ == '__main__':
    main()
