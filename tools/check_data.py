#!/usr/bin/env python
"""Check an info file's cameras, poses and timestamps before generating labels from it.

    python tools/check_data.py --info-file data/mycar/shelfocc_nerfstudio_infos_all.pkl \\
        [--data-root data/mycar] --out-dir work_dirs/check_mycar [--camera-height 1.55] [--strict]

Writes ``report.json``, ``report.md``, ``rig_bev.png``, ``rig_side.png`` and ``trajectory.png``
into ``--out-dir`` and prints one line per warning (the checks:
``shelfocc/converters/checks.py``). Exit code 0, or 1 with ``--strict`` when something warned,
2 when the info file cannot be read.
"""
import argparse
import logging
import sys

from shelfocc.converters.check_report import image_findings, summary_lines, write_report
from shelfocc.converters.checks import CheckConfig, check_frames, normalize_infos
from shelfocc.fileio import InputError
from shelfocc.fileio.infos import load_infos


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--info-file', required=True, help='v2 (or BEVDet-style) info pickle')
    p.add_argument('--data-root', default=None, help='also check the images under this root (existence, size)')
    p.add_argument('--out-dir', required=True, help='folder for the report and figures')
    p.add_argument('--img-prefix', default='samples/{cam}', help='folder of bare image file names')
    p.add_argument('--camera-height', type=float, default=CheckConfig.camera_height,
                   help='the cameras\' mounting height above the road, m (nuScenes-like car: 1.55)')
    p.add_argument('--strict', action='store_true', help='exit 1 when any check warns')
    return p.parse_args(argv)


def main(argv=None):
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    args = parse_args(argv)
    cfg = CheckConfig(camera_height=args.camera_height)
    try:
        _, infos = load_infos(args.info_file)
        if not infos:
            raise InputError(f'{args.info_file}: no frames')
        frames = normalize_infos(infos)
    except (InputError, KeyError, ValueError, TypeError) as e:
        print(f'error: {args.info_file}: {e}', file=sys.stderr)
        return 2
    report = check_frames(frames, cfg)
    if args.data_root:
        extra = image_findings(frames, args.data_root, args.img_prefix)
        report['findings'] += [f.__dict__ for f in extra]
        report['warnings'] += sum(f.level == 'warn' for f in extra)
    paths = write_report(report, frames, args.out_dir, args.info_file, cfg)
    for line in summary_lines(report):
        print(line)
    print('report: ' + ', '.join(paths))
    return 1 if args.strict and report['warnings'] else 0


if __name__ == '__main__':
    sys.exit(main())
