"""Score Occ3D-layout label folders against Occ3D GT (official mask_camera protocol, optional RayIoU).

    python tools/eval_labels.py --pred-root outputs/shelfocc/v1 --gt-root data/occ3d \
        [--json results.json] [--info-file infos_val.pkl --rayiou] [--allow-missing] \
        [--preset occ3d-waymo | --meta <label set>/meta.json]

Both roots hold ``<root>/<scene>/<token>/labels.npz`` (a root with a ``gts/`` folder works too).
"""
import argparse
import logging
import os
import sys

from shelfocc.core.classes import CLASS_SETS, get_class_set
from shelfocc.core.grid import get_grid
from shelfocc.fileio import InputError
from shelfocc.scoring import evaluate_label_dirs, format_results, save_results, target_from_meta


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--pred-root', required=True, help='predicted / pseudo-label Occ3D folder')
    p.add_argument('--gt-root', required=True, help='Occ3D GT folder (or dataset root with gts/)')
    p.add_argument('--json', help='write the scores (and the confusion matrix) to this JSON file')
    p.add_argument('--info-file', help='v2 info pickle (scene_name, token, timestamp, ego2global, '
                   'lidar_points.lidar2ego): needed for --rayiou')
    p.add_argument('--rayiou', action='store_true', help='also compute RayIoU (SparseOcc)')
    p.add_argument('--allow-missing', action='store_true',
                   help='score the GT frames that have a prediction instead of failing')
    p.add_argument('--tokens', nargs='+', help='evaluate only these sample tokens')
    p.add_argument('--preset', choices=sorted(CLASS_SETS), default='occ3d-nuscenes',
                   help='grid and class list of the labels (default occ3d-nuscenes)')
    p.add_argument('--meta', help="take grid and class list from a label set's meta.json instead of --preset")
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--debug', action='store_true', help='show the Python traceback of an error')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    if args.json and os.path.isdir(args.json):
        print(f'error: --json {args.json} is a folder; give a file name, e.g. '
              f'{os.path.join(args.json, "scores.json")}', file=sys.stderr)
        return 2
    try:
        classes, shape = (target_from_meta(args.meta) if args.meta
                          else (get_class_set(args.preset), get_grid(args.preset).shape))
        result = evaluate_label_dirs(args.pred_root, args.gt_root, info_file=args.info_file,
                                     rayiou=args.rayiou, allow_missing=args.allow_missing,
                                     tokens=args.tokens, progress=not args.no_progress,
                                     class_set=classes, grid_shape=shape)
    except InputError as e:
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    print(format_results(result))
    if args.json:
        try:
            save_results(args.json, result)
        except OSError as e:
            if args.debug:
                raise
            print(f'error: --json {args.json}: cannot write ({e.strerror or e})', file=sys.stderr)
            return 2
        print(f'\nwrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
