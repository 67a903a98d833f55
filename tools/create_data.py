"""Convert a raw dataset into ShelfOcc info files (mm-style ``create_data.py``).

    python tools/create_data.py nuscenes --root-path data/nuscenes --version v1.0-trainval \\
        --out-dir data/nuscenes [--max-sweeps 10 [--cam-sweeps]] [--scenes scene-0916 ...]

    python tools/create_data.py nerfstudio --root data/mycar --out-dir data/mycar \\
        [--split-by none|interval|filenames] [--val-every 5] [--ref-camera CAM]

    python tools/create_data.py colmap --model data/mycar/sparse/0 --rig data/mycar/rig.json \
        --root data/mycar/images --out-dir data/mycar [--scale S] [--scale-tol 0.05] [...]

Writes ``<out-dir>/<extra-tag>_infos_{all,train,val}.pkl`` (``test`` for v1.0-test). ``nerfstudio``
reads ``<root>/transforms.json`` with the extra keys of :mod:`shelfocc.converters.nerfstudio`
(per image ``camera``, ``timestamp``, ``frame``; top level ``rig``). ``colmap`` reads a COLMAP text
model (``cameras.txt``, ``images.txt``) and a rig JSON (:mod:`shelfocc.converters.colmap`): image names
``<camera>/<frame>.<ext>`` or listed in the rig file, poses world-to-camera, a metric world with z up.
"""
import argparse
import logging
import sys

from shelfocc.converters import NuScenesConverterConfig, create_nuscenes_infos
from shelfocc.converters.colmap import ColmapConverterConfig, create_colmap_infos
from shelfocc.converters.nerfstudio import SPLIT_BY, NerfstudioConverterConfig, create_nerfstudio_infos
from shelfocc.fileio import InputError
from shelfocc.fileio.paths import LABELS_SUBDIR


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='dataset', required=True)
    n = sub.add_parser('nuscenes', help='raw nuScenes (nuscenes-devkit layout)')
    n.add_argument('--root-path', required=True, help='nuScenes data root (samples/, sweeps/, <version>/)')
    n.add_argument('--version', default='v1.0-trainval', choices=['v1.0-trainval', 'v1.0-mini', 'v1.0-test'])
    n.add_argument('--out-dir', required=True, help='folder for the info files')
    n.add_argument('--extra-tag', default='shelfocc_nuscenes', help='info file name prefix')
    n.add_argument('--table-dir', default=None, help='folder of the JSON tables if not <root-path>/<version>')
    n.add_argument('--max-sweeps', type=int, default=0, help='LiDAR sweeps to list per keyframe')
    n.add_argument('--cam-sweeps', action='store_true', help='also list camera sweeps')
    n.add_argument('--occ-dir', default=LABELS_SUBDIR, help='Occ3D GT folder relative to the root')
    n.add_argument('--check-files', action='store_true', help='fail on missing image/LiDAR files')
    n.add_argument('--scenes', nargs='+', default=None, help='convert only these scene names')
    n.add_argument('--reader', choices=['auto', 'devkit', 'builtin'], default='auto',
                   help='table reader: devkit needs all 13 tables')
    s = sub.add_parser('nerfstudio', help='your own cameras: a nerfstudio transforms.json with a rig')
    s.add_argument('--root', required=True, help='folder of transforms.json; image paths are relative to it')
    s.add_argument('--out-dir', required=True, help='folder for the info files')
    s.add_argument('--transforms', default=None, help='the transforms file if not <root>/transforms.json')
    s.add_argument('--extra-tag', default='shelfocc_nerfstudio', help='info file name prefix')
    _own_camera_options(s)
    c = sub.add_parser('colmap', help='your own cameras: a COLMAP text model and a rig file')
    c.add_argument('--model', required=True, help='folder of cameras.txt and images.txt')
    c.add_argument('--rig', required=True, help='rig JSON: {"rig": {camera: {"cam2ego": 4x4}}, "fps": Hz, '
                   '"images": {NAME: {camera, frame, timestamp}}}')
    c.add_argument('--root', required=True, help='the image root (COLMAP\'s --image_path); names are relative to it')
    c.add_argument('--out-dir', required=True, help='folder for the info files')
    c.add_argument('--extra-tag', default='shelfocc_colmap', help='info file name prefix')
    c.add_argument('--scale', type=float, default=None, help='multiply the model\'s world coordinates by this')
    c.add_argument('--scale-tol', type=float, default=0.05,
                   help='refuse a model whose camera baselines differ from the rig\'s by more than this fraction '
                        '(negative: no check)')
    _own_camera_options(c)
    return p.parse_args(argv)


def _own_camera_options(s):
    s.add_argument('--split-by', choices=SPLIT_BY, default='none',
                   help='none: one "all" file; interval: every --val-every-th sample is val; filenames: '
                        'train_filenames / val_filenames / test_filenames')
    s.add_argument('--val-every', type=int, default=5, help='period of --split-by interval')
    s.add_argument('--scene-name', default=None, help='scene name (default: the file\'s scene_name, else the '
                   'root folder name)')
    s.add_argument('--ref-camera', default=None, help='camera whose ego pose and timestamp are the sample\'s '
                   '(default: the first camera of rig)')
    s.add_argument('--occ-dir', default=LABELS_SUBDIR, help='optional GT folder relative to the root')
    s.add_argument('--check-files', action='store_true', help='fail on missing images')


def _nerfstudio(args) -> dict:
    cfg = NerfstudioConverterConfig(scene_name=args.scene_name, ref_camera=args.ref_camera,
                                    split_by=args.split_by, val_every=args.val_every, occ_dir=args.occ_dir,
                                    check_files=args.check_files)
    return create_nerfstudio_infos(args.root, args.out_dir, args.extra_tag, cfg, transforms=args.transforms)


def _colmap(args) -> dict:
    cfg = ColmapConverterConfig(scene_name=args.scene_name, ref_camera=args.ref_camera, split_by=args.split_by,
                                val_every=args.val_every, occ_dir=args.occ_dir, check_files=args.check_files,
                                scale=args.scale, scale_tol=None if args.scale_tol < 0 else args.scale_tol)
    return create_colmap_infos(args.model, args.rig, args.root, args.out_dir, args.extra_tag, cfg)


def _nuscenes(args):
    cfg = NuScenesConverterConfig(max_sweeps=args.max_sweeps, cam_sweeps=args.cam_sweeps,
                                  occ_dir=args.occ_dir, check_files=args.check_files)
    use_devkit = {'auto': None, 'devkit': True, 'builtin': False}[args.reader]
    return create_nuscenes_infos(args.root_path, args.version, args.out_dir, args.extra_tag, cfg,
                                 scenes=args.scenes, table_dir=args.table_dir, use_devkit=use_devkit)


def main(argv=None):
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    args = parse_args(argv)
    try:
        written = {'nerfstudio': _nerfstudio, 'colmap': _colmap, 'nuscenes': _nuscenes}[args.dataset](args)
    except InputError as e:
        print(f'error: {e}', file=sys.stderr)
        return 2
    for split, path in written.items():
        print(f'{split:6s} {path}')
    return 0

if __name__ == '__main__':
    sys.exit(main())
