"""Estimate the quality of a label folder without ground truth, from the foundation-model caches alone.

    python tools/estimate_label_quality.py --data-root data/nuscenes --info-file infos.pkl \
        --depth-root cache/depth --semantic-root cache/semantics --labels-root outputs/labels [--json OUT]

Each keyframe's labels are compared with the cached depth and semantics of OTHER keyframes (held
out: a frame's own views are never used, so labels that copy their inputs gain nothing). Writes a
``score`` in [0, 1] (higher is better) and its components; see shelfocc.labelgen.quality.
"""
import argparse
import json
import sys

from shelfocc.fileio import InputError, write_json
from shelfocc.labelgen.quality import QualityConfig, estimate_label_quality


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--data-root', required=True, help='dataset root the info file paths are relative to')
    p.add_argument('--info-file', required=True, help='v2-style info pickle (README "Input contract")')
    p.add_argument('--depth-root', required=True, help='depth cache root')
    p.add_argument('--semantic-root', required=True, help='semantic cache root')
    p.add_argument('--labels-root', required=True, help='label folder (<root>/gts/<scene>/<token>/labels.npz)')
    p.add_argument('--scenes', nargs='+', default=None, help='only these scenes')
    p.add_argument('--stride', type=int, default=QualityConfig.stride, help='pixel stride of the held-out views')
    p.add_argument('--json', default=None, help='write the estimate to this JSON file')
    p.add_argument('--debug', action='store_true', help='show the Python traceback of an error')
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    try:
        res = estimate_label_quality(args.data_root, args.info_file, args.depth_root, args.semantic_root,
                                     args.labels_root, cfg=QualityConfig(stride=args.stride), scenes=args.scenes)
    except InputError as e:
        if args.debug:
            raise
        print(f'error: {e}', file=sys.stderr)
        return 2
    short = {k: v for k, v in res.items() if k not in ('scenes', 'per_class_iou')}
    print(json.dumps(short, indent=1))
    for name, s in res['scenes'].items():
        sc = 'n/a' if s['score'] is None else f'{100 * s["score"]:.1f}'
        print(f'{name}: score {sc} ({s["frames_scored"]} frames, {s["seconds"]} s)')
    if args.json:
        try:
            write_json(args.json, res)
        except OSError as e:     # named by shelfocc.fileio (a folder in its place, a full disk)
            if args.debug:
                raise
            print(f'error: --json {args.json}: cannot write ({e})', file=sys.stderr)
            return 2
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
