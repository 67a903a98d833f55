#!/usr/bin/env python
"""Label quality under foundation-model noise it was not tuned on: the robustness suite (issue 8).

Runs ONE engine configuration (the defaults, or --config / --cfg-options), its ablations and the
naive baseline (shelfocc.labelgen.ablations.VARIANTS) on every noise profile
(shelfocc.synthetic.profiles.FM_PROFILES) x layout (LAYOUTS) of the synthetic sequence, and on
the real-geometry case (SurroundOcc LiDAR keyframes of ../shared/realdata rendered into the six
nuScenes cameras, clean and through the simulated foundation model; skipped when absent). Prints
one table (mIoU15, IoU, occupied-voxel precision and recall, dyn-in-free, per-class IoU) and a
per-case summary, and writes JSON (command, machine, date, version, figures).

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
                   help='depth/semantic map size')
    p.add_argument('--real-profiles', nargs='*', default=list(REAL_PROFILES),
                   help='profiles of the real-geometry case (clean = the LiDAR render itself)')
    p.add_argument('--no-real', action='store_true', help='skip the real-geometry case')
    p.add_argument('--realdata', default=None, help='folder of the real data (default ../shared/realdata)')
    p.add_argument('--config', default=None, help='engine config file (default: the engine defaults)')
    p.add_argument('--cfg-options', nargs='+', default=None, metavar='KEY=VALUE',
                   help='engine config overrides, e.g. conf_filter.band_abs=0.8')
    p.add_argument('--work-dir', default=os.path.join(REPO, 'work_dirs', 'bench_label_quality'))
    p.add_argument('--json', default=os.path.join(REPO, 'results', 'bench_label_quality.json'),
                   help="results file ('' to skip)")
    p.add_argument('--table', default=None, help='also write the markdown table here')
    return p.parse_args(argv)


def label_function():
    """The package's public ``run_labels`` (shelfocc.runs; shelfocc.labelgen.runner before the
    runs redesign), or None: the suite then calls tools/create_shelfocc_labels.py."""
    import importlib
    for mod in ('shelfocc.runs', 'shelfocc.labelgen.runner'):
        try:
            return importlib.import_module(mod).run_labels
        except (ImportError, AttributeError):
            continue
    return None


def _record(argv, data, note):
    """The results record (shelfocc.results when present, the same keys otherwise)."""
    try:
        from shelfocc.results import command_line, make_record
        return make_record(command_line(argv, script='benchmarks/bench_label_quality.py'), data, note=note)
    except ImportError:
        import datetime
        import platform

        from shelfocc.version import __version__
        args = ' '.join(argv if argv is not None else sys.argv[1:])
        return dict(command=f'python benchmarks/bench_label_quality.py {args}'.strip(),
                    machine=dict(cores=os.cpu_count(), platform=platform.platform(), python=platform.python_version(),
                                 loadavg_1_5_15=[round(v, 2) for v in os.getloadavg()]),
                    date=datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ'),
                    version=__version__, note=note, data=data)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    from shelfocc.fileio import write_bytes, write_json
    from shelfocc.labelgen.config import parse_cfg_options
    from shelfocc.robustness.suite import format_tables, run_suite
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    try:
        res = run_suite(os.path.abspath(args.work_dir), args.profiles, args.layouts, args.variants,
                        frames=args.frames, map_hw=tuple(args.map_hw), real=not args.no_real,
                        real_profiles=args.real_profiles, realdata=args.realdata, config_file=args.config,
                        base_overrides=parse_cfg_options(args.cfg_options) if args.cfg_options else None,
                        label_fn=label_function())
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
    if args.json:
        write_json(args.json, _record(argv, res, note))
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
