#!/usr/bin/env python
"""Label quality under foundation-model noise it was not tuned on: the robustness suite (issue 8).

Runs ONE engine configuration (the defaults, or --config / --cfg-options), its ablations and the
naive baseline (shelfocc.labelgen.ablations.VARIANTS) on every noise profile
(shelfocc.synthetic.profiles.FM_PROFILES) x layout (LAYOUTS) of the synthetic sequence, and on
the real-geometry case (SurroundOcc LiDAR keyframes of ../shared/realdata rendered into the six
nuScenes cameras, clean and through the simulated foundation model; skipped when absent). Prints
one table (mIoU15, IoU, occupied-voxel precision and recall, dyn-in-free, per-class IoU) and a
per-case summary, and writes results/bench_label_quality.json (command, machine and load at the start,
date, version, figures) for a run of the default workload (--results FILE for any other run).

Sequences, simulated caches and label sets are cached under --work-dir by the hash of what made
them: a second run re-scores only. Defaults: 16 keyframes, 6 cameras, 225x400 maps.

    python benchmarks/bench_label_quality.py                                  # the whole suite
    python benchmarks/bench_label_quality.py --profiles default harsh --layouts default --variants full naive
"""
import argparse
import logging
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from shelfocc.results import Recorder, add_arguments  # noqa: E402


def parse_args(argv=None):
    from shelfocc.labelgen.ablations import VARIANTS
    from shelfocc.robustness.suite import DEFAULT_FRAMES, DEFAULT_MAP_HW, REAL_PROFILES
    from shelfocc.synthetic.profiles import FM_PROFILES, LAYOUTS
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--profiles', nargs='+', default=list(FM_PROFILES), help=f'of {list(FM_PROFILES)}')
    p.add_argument('--layouts', nargs='+', default=list(LAYOUTS), help=f'of {list(LAYOUTS)}')
    p.add_argument('--variants', nargs='+', default=list(VARIANTS), help=f'of {list(VARIANTS)}')
    p.add_argument('--frames', type=int, default=DEFAULT_FRAMES, help='keyframes per synthetic sequence')
    p.add_argument('--map-hw', type=int, nargs=2, default=list(DEFAULT_MAP_HW), metavar=('H', 'W'),
                   help='depth/semantic map size (the profiles are scaled to the same angular size: '
                        'synthetic.profiles.at_map_size)')
    p.add_argument('--real-profiles', nargs='*', default=list(REAL_PROFILES),
                   help='profiles of the real-geometry case (clean = the LiDAR render itself)')
    p.add_argument('--no-real', action='store_true', help='skip the real-geometry case')
    p.add_argument('--realdata', default=None, help='folder of the real data (default ../shared/realdata)')
    p.add_argument('--config', default=None, help='engine config file (default: the engine defaults)')
    p.add_argument('--cfg-options', nargs='+', default=None, metavar='KEY=VALUE',
                   help='engine config overrides, e.g. conf_filter.band_abs=0.8')
    p.add_argument('--work-dir', default=os.path.join(REPO, 'work_dirs', 'bench_label_quality'))
    p.add_argument('--table', default=None, help='also write the markdown table here')
    add_arguments(p, 'bench_label_quality')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    from shelfocc.fileio import write_bytes
    from shelfocc.labelgen.config import parse_cfg_options
    from shelfocc.robustness.suite import format_tables, run_suite
    from shelfocc.runs import run_labels
    recorder = Recorder(args, argv)           # the machine, its load and the date at the start
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    try:
        res = run_suite(os.path.abspath(args.work_dir), args.profiles, args.layouts, args.variants,
                        frames=args.frames, map_hw=tuple(args.map_hw), real=not args.no_real,
                        real_profiles=args.real_profiles, realdata=args.realdata, config_file=args.config,
                        base_overrides=parse_cfg_options(args.cfg_options) if args.cfg_options else None,
                        label_fn=run_labels)
    except (KeyError, ValueError, FileNotFoundError) as e:
        print(f'error: {e}', file=sys.stderr)
        return 2
    print('[3/3] results')
    table = format_tables(res)
    print(table)
    secs = time.perf_counter() - t0
    load1 = os.getloadavg()
    note = (f'{secs / 60:.1f} min wall; load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end '
            f'({os.cpu_count()} cores)')
    print(note)
    if args.table:
        write_bytes(args.table, (table + '\n').encode())
    if not args.note:
        args.note = note
    recorder.save(res)
    return 0


if __name__ == '__main__':
    sys.exit(main())
