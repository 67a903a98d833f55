"""Render Occ3D-layout label folders to PNG: BEV, camera-mask overlay, 3D voxels, and GT comparison.

    python tools/visualize_labels.py --labels outputs/shelfocc/v1 [--gt data/occ3d] --out-dir vis \
        [--tokens T1 T2 | --max-frames 4] [--scale 2] [--no-3d] [--info-file I] \
        [--preset occ3d-waymo | --meta <label set>/meta.json]

A frame whose label file is damaged is named (``FAILED <scene>/<token>: ...``) and skipped, the others are
rendered, and the exit code is 1; a bad root or option exits 2.

Writes ``<out-dir>/<scene>/<frame>_<token>_{bev,mask,3d,compare}.png`` (``compare`` only with
``--gt``; ``<frame>`` is the frame's index in its scene in time order, from ``--info-file`` or the
label set's own ``shelfocc_infos.pkl``; without either the names start with the token).
BEV images: x forward is up, y left is left. Colours, legend and the free label follow the labels'
class list: ``--preset`` or ``--meta`` when given, else the label set's own ``meta.json`` (beside its
``gts/``), else Occ3D-nuScenes; each preset has its palette, another list gets
colours derived from its label ids (``shelfocc/vis/palette.py``).
"""
import argparse
import logging
import sys

from shelfocc.core.classes import CLASS_SETS, get_class_set
from shelfocc.core.grid import get_grid
from shelfocc.fileio import InputError
from shelfocc.vis.runner import label_set_target, visualize_label_dirs


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--labels', required=True, help='label folder (<root>/<scene>/<token>/labels.npz)')
    p.add_argument('--gt', help='GT folder of the same layout: adds the comparison figure')
    p.add_argument('--out-dir', required=True, help='where the PNGs go')
    sel = p.add_mutually_exclusive_group()
    sel.add_argument('--tokens', nargs='+', help='render only these sample tokens')
    sel.add_argument('--max-frames', type=int, help='render at most this many frames')
    p.add_argument('--scale', type=int, default=2, help='BEV pixels per voxel column (default 2)')
    p.add_argument('--no-3d', action='store_true', help='skip the (slower) 3D view')
    p.add_argument('--info-file', help='infos giving the frame order (default: the label set\'s '
                   'shelfocc_infos.pkl beside its gts/, when present)')
    tgt = p.add_mutually_exclusive_group()
    tgt.add_argument('--preset', choices=sorted(CLASS_SETS), default=None,
                     help='class list and grid of the labels (default: the label set\'s meta.json, else '
                          'occ3d-nuscenes)')
    tgt.add_argument('--meta', help="take grid and class list from this label set's meta.json")
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--debug', action='store_true', help='show the Python traceback of an error')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    if args.scale < 1 or (args.max_frames is not None and args.max_frames < 1):
        print('error: --scale and --max-frames must be positive', file=sys.stderr)
        return 2
    failed = {}
    try:
        if args.preset:
            class_set, grid = get_class_set(args.preset), get_grid(args.preset)
        else:
            class_set, grid = label_set_target(args.labels, args.meta)
        paths = visualize_label_dirs(args.labels, args.out_dir, gt_root=args.gt, tokens=args.tokens,
                                     max_frames=args.max_frames, scale=args.scale,
                                     with_3d=not args.no_3d, progress=not args.no_progress,
                                     info_file=args.info_file, failed=failed, class_set=class_set, grid=grid)
    except (InputError, OSError) as e:     # OSError: a write that failed (a full disk), named by fileio
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    print(f'wrote {len(paths)} images under {args.out_dir}')
    for frame, err in failed.items():
        print(f'  FAILED {frame}: {err}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
