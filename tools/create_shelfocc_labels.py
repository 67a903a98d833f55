#!/usr/bin/env python
"""Generate ShelfOcc voxel labels from depth and semantic caches (label engine, steps 3 to 7).

Example::

    python tools/create_shelfocc_labels.py --data-root data/nuscenes \
        --info-file data/nuscenes/shelfocc_infos_val.pkl --depth-root data/cache/depth \
        --semantic-root data/cache/semantics --out-dir data/shelfocc/v1
"""
import argparse
import logging
import os
import sys

from shelfocc.fileio import InputError
from shelfocc.labelgen.ablations import RELEASE_0_1_0
from shelfocc.labelgen.config import merge_overrides, parse_cfg_options
from shelfocc.runs import read_status, run_labels
from shelfocc.runs.options import engine_config_from


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--data-root', required=True, help='root that image paths in the infos are relative to')
    p.add_argument('--info-file', required=True, help='v2-style info pickle (metainfo + data_list)')
    p.add_argument('--depth-root', required=True, help='depth cache root (<rel>/<stem>.npz)')
    p.add_argument('--semantic-root', required=True, help='semantic cache root (<rel>/<stem>.png)')
    p.add_argument('--out-dir', required=True, help='output root (gts/<scene>/<token>/labels.npz)')
    p.add_argument('--config', default=None, help='engine config file (default: built-in defaults, '
                   'the same as configs/labelgen/shelfocc_nus.py)')
    p.add_argument('--cfg-options', nargs='+', default=[], metavar='KEY=VALUE',
                   help='override config keys, e.g. conf_filter.min_points=2')
    p.add_argument('--no-temporal', action='store_true', help='ablation: every frame on its own')
    p.add_argument('--no-dynamic', action='store_true', help='ablation: all points treated as static')
    p.add_argument('--no-conf-filter', action='store_true', help='ablation: no ray-counting filter or pruning')
    p.add_argument('--no-calibration', action='store_true',
                   help='ablation: no depth self-calibration (calibration.depth_scale=False)')
    p.add_argument('--no-ground-snap', action='store_true',
                   help='ablation: no height-field prior on the ground (ground.snap=False)')
    p.add_argument('--no-front-test', action='store_true',
                   help='ablation: no consensus test in front of surfaces (conf_filter.front_test=False)')
    p.add_argument('--no-subvoxel', action='store_true',
                   help="ablation: the paper's voxel-level ray count, no sub-voxel evidence "
                        '(conf_filter.subvoxel_div=0)')
    p.add_argument('--no-dynamic-rays', action='store_true',
                   help="ablation: dynamic points untested against the frame's own rays (dynamic.ray_evidence=False)")
    p.add_argument('--motion-split', action='store_true',
                   help='stationary dynamic-class objects join the static map (motion.enabled=True; opt-in)')
    p.add_argument('--no-motion-split', action='store_true',
                   help="ablation: every dynamic-class object per frame, as in the paper (motion.enabled=False)")
    p.add_argument('--tracking', action='store_true',
                   help='moving dynamic-class objects tracked, accumulated in their object frame and put back in '
                        'each frame (tracking.enabled=True; opt-in; with --motion-split on the moving ones only)')
    p.add_argument('--no-tracking', action='store_true',
                   help='ablation: no tracked accumulation, moving objects per frame (tracking.enabled=False)')
    p.add_argument('--release-0.1.0', dest='release_010', action='store_true',
                   help="shelfocc 0.1.0's computation (labelgen.ablations.RELEASE_0_1_0), e.g. to compare speed")
    p.add_argument('--static-fusion', choices=['raycount', 'tsdf'], default=None,
                   help='static fusion (conf_filter.static_fusion): the paper\'s ray-count filter (default) '
                        'or a TSDF fused over the sequence')
    p.add_argument('--scenes', nargs='+', default=None, help='only these scene names')
    p.add_argument('--workers', type=int, default=1, help='scenes processed in parallel')
    p.add_argument('--overwrite', action='store_true', help='redo finished scenes')
    p.add_argument('--quiet', action='store_true', help='no progress bar, warnings only')
    p.add_argument('--estimate-quality', action='store_true',
                   help='record the GT-free label-quality estimate (per scene and overall) in meta.json')
    p.add_argument('--debug', action='store_true',
                   help='show the Python traceback of an error (and of each failed scene)')
    return p.parse_args(argv)


def check_paths_and_workers(args) -> str | None:
    """The message refusing ``args`` before any work (a missing data root, fewer than one worker)."""
    if args.workers < 1:
        return f'--workers must be at least 1, got {args.workers}'
    if not os.path.isdir(args.data_root):
        return f'--data-root {args.data_root}: no such folder'
    return None


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format='%(asctime)s %(levelname)s %(name)s: %(message)s')
    bad = check_paths_and_workers(args)
    if bad:
        print(f'error: {bad}', file=sys.stderr)
        return 2
    try:
        overrides = parse_cfg_options(args.cfg_options)
        if args.no_temporal:
            overrides['temporal'] = False
        if args.no_dynamic:
            overrides.setdefault('dynamic', {})['enabled'] = False
        if args.no_conf_filter:
            overrides.setdefault('conf_filter', {})['enabled'] = False
        if args.no_calibration:
            overrides.setdefault('calibration', {})['depth_scale'] = False
        if args.no_ground_snap:
            overrides.setdefault('ground', {})['snap'] = False
        if args.no_front_test:
            overrides.setdefault('conf_filter', {})['front_test'] = False
        if args.no_subvoxel:
            overrides.setdefault('conf_filter', {})['subvoxel_div'] = 0
        if args.no_dynamic_rays:
            overrides.setdefault('dynamic', {})['ray_evidence'] = False
        if args.motion_split:
            overrides.setdefault('motion', {})['enabled'] = True
        if args.no_motion_split:
            overrides.setdefault('motion', {})['enabled'] = False
        if args.tracking:
            overrides.setdefault('tracking', {})['enabled'] = True
        if args.no_tracking:
            overrides.setdefault('tracking', {})['enabled'] = False
        if args.release_010:
            overrides = merge_overrides(RELEASE_0_1_0, overrides)
        if args.static_fusion:
            overrides.setdefault('conf_filter', {})['static_fusion'] = args.static_fusion
        cfg = engine_config_from(args.config, overrides)
        summary = run_labels(args.data_root, args.info_file, args.depth_root, args.semantic_root,
                             args.out_dir, cfg, scenes=args.scenes, workers=args.workers,
                             overwrite=args.overwrite, progress=not args.quiet,
                             estimate_quality=args.estimate_quality)
    except (InputError, KeyError, ValueError, TypeError, OSError) as e:
        # OSError: a write that failed (a full disk), named by shelfocc.fileio; str(KeyError) quotes
        # its message: print the message itself
        if args.debug:
            raise
        print(f'error: {e.args[0] if isinstance(e, KeyError) and e.args else e}', file=sys.stderr)
        return 2
    print(f"scenes finished: {len(summary['finished'])}, skipped (complete): {len(summary['skipped'])}, "
          f"failed: {len(summary['failed'])}")
    for scene, err in summary['failed'].items():
        print(f'  FAILED {scene}: {err}', file=sys.stderr)
        if args.debug:
            print((read_status(args.out_dir, scene) or {}).get('traceback', ''), file=sys.stderr)
    return 1 if summary['failed'] else 0


if __name__ == '__main__':
    sys.exit(main())
