#!/usr/bin/env python
"""Generate the embedded synthetic nuScenes-like data root (images, infos, depth/semantic caches,
simulated foundation-model caches and Occ3D GT).

Example::

    python tools/make_synthetic.py --out-dir work_dirs/synthetic
    python tools/make_synthetic.py --out-dir work_dirs/synth_tiny --config configs/synthetic/tiny.py
    # also in Occ3D-Waymo ids: <out>/gts_occ3d-waymo, <out>/semantics/{gt,sim}_occ3d-waymo
    python tools/make_synthetic.py --out-dir work_dirs/synthetic --class-list occ3d-waymo
    # SSCBench-KITTI-360 ids, GT voxelized again on its 0.2 m grid (256 x 256 x 32)
    python tools/make_synthetic.py --out-dir work_dirs/synthetic --class-list sscbench-kitti360
"""
import argparse
import logging
import os
import sys

from shelfocc.fileio import InputError
from shelfocc.synthetic import SyntheticConfig, generate, load_config
from shelfocc.synthetic.relabel import CLASS_TABLES, relabel_root


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out-dir', required=True, help='data root to write')
    p.add_argument('--config', default=None,
                   help='plain-python config (key = value), default: built-in defaults '
                        '(the same as configs/synthetic/default.py)')
    p.add_argument('--frames', type=int, default=None, help='keyframes per scene (overrides the config)')
    p.add_argument('--scenes', type=int, default=None, help='number of scenes (overrides the config)')
    p.add_argument('--seed', type=int, default=None, help='master seed (overrides the config)')
    p.add_argument('--no-fm', action='store_true', help='skip the simulated foundation-model caches')
    p.add_argument('--overwrite', action='store_true', help='rewrite every file')
    p.add_argument('--class-list', choices=sorted(CLASS_TABLES), default=None,
                   help='also write the GT and semantic caches in the ids of this class list '
                        '(gts_<list>/, semantics/<source>_<list>/; shelfocc/synthetic/relabel.py)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format='%(asctime)s %(levelname)s %(name)s: %(message)s')
    overrides = dict(num_frames=args.frames, num_scenes=args.scenes, seed=args.seed,
                     simulate_fm=False if args.no_fm else None)
    try:
        if args.config:
            cfg = load_config(args.config, **overrides)
        else:
            cfg = SyntheticConfig(**{k: v for k, v in overrides.items() if v is not None})
        print('config:', cfg.to_dict())
        s = generate(cfg, args.out_dir, overwrite=args.overwrite, progress=not args.quiet)
        if args.class_list:
            n = relabel_root(args.out_dir, args.class_list)
            print(f'relabelled to {args.class_list}: {n["labels"]} label files, {n["semantics"]} semantic maps')
    except (InputError, KeyError, ValueError, FileNotFoundError) as e:
        print(f'error: {e}', file=sys.stderr)
        return 2
    print(f'\n{"out_dir":<16}{os.path.abspath(s["out_dir"])}')
    print(f'{"frames":<16}{s["frames"]} ({cfg.num_scenes} scene(s) x {cfg.num_frames}, {len(cfg.cameras)} cameras)')
    print(f'{"views rendered":<16}{s["views_rendered"]}{"  (complete root, skipped)" if s["skipped"] else ""}')
    print(f'{"seconds":<16}{s["seconds"]:.1f} wall, {s["cpu_seconds"]:.1f} CPU (all threads)')
    for k, v in sorted(s['timings'].items()):
        print(f'  {k:<14}{v:6.1f} s wall {s["cpu_timings"].get(k, 0.0):6.1f} s CPU')
    return 0


if __name__ == '__main__':
    sys.exit(main())
