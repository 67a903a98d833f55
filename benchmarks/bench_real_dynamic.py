#!/usr/bin/env python
"""Dynamic objects on real geometry: why the motion-aware split loses on the clean real-geometry case (issue 9).

The real-geometry case of the robustness suite (``shelfocc/robustness/lidar_case.py``) renders, at each
keyframe, every annotated object's accumulated LiDAR points at that keyframe's box. nuScenes boxes of parked
objects jitter from keyframe to keyframe, so the rendered input moves a parked object by its annotation
jitter, which a fusion over the sequence spreads. This benchmark measures whether that explains the split's
loss, and which objects lose:

1. per class, the annotated objects of the 11 keyframes, how far their boxes move (global frame), and how many
   of the class's LiDAR points lie in a box (the GT moves them with it) or outside every box (the GT keeps
   those in their own keyframe: an unannotated parked bicycle is there in each keyframe as that scan's points);
2. the engine's full configuration, the opt-in ``motion_split`` and ``motion_tracking`` and naive fusion on the
   real-geometry case as the suite builds it (``real/...``) and on its diagnostic variant (``real_parked/...``),
   in which every parked object (``lidar_case.pin_parked_boxes``: its box moves less than 1 m over the
   keyframes and less than 0.5 m between two) sits at its mean pose, in the GT and the rendered input alike, as
   real cameras would see it: mIoU15, the mean IoU over the dynamic classes present, dyn-in-free, and the IoU
   and recall of each dynamic class.

Prints both tables and writes results/bench_real_dynamic.json (``--results``; see shelfocc.results). Needs
``../shared/realdata`` (exits with an error where it is absent).

    python benchmarks/bench_real_dynamic.py
"""
import argparse
import os
import sys
import time

import numpy as np

from shelfocc.results import Recorder, add_arguments

VARIANTS = ('full', 'motion_split', 'motion_tracking', 'naive')


def box_motion(realdata: str | None) -> list:
    """Per class of the annotated boxes or of dynamic-class LiDAR points: ``[class, objects, parked, median
    displacement (m), largest (m), LiDAR points in a box, outside every box]`` (the case's GT keeps the points
    outside every box in their own keyframe)."""
    from shelfocc.core.classes import OCC3D_NUSCENES
    from shelfocc.robustness.lidar_case import Accumulation, box_tracks, load_keyframes, pin_parked_boxes
    frames = load_keyframes(realdata)
    tracks = box_tracks(frames)
    parked = set(pin_parked_boxes(frames)[1])
    classes = {}
    for f in frames:
        for tok, c in zip(f['box_tokens'], f['box_classes']):
            classes[str(tok)] = OCC3D_NUSCENES.names[int(c)]
    acc = Accumulation(frames)
    boxed = np.concatenate([lab for parts in acc.objects.values() for _, lab in parts] + [np.zeros(0, np.uint8)])
    loose = np.concatenate([lab for _, lab in acc.own] + [np.zeros(0, np.uint8)])
    names = set(classes.values()) | {OCC3D_NUSCENES.names[int(c)] for c in np.unique(np.r_[boxed, loose])}
    rows = []
    for name in sorted(names):
        toks = [t for t, c in classes.items() if c == name]
        disp = [float(np.linalg.norm(tracks[t][-1][2][:2] - tracks[t][0][2][:2])) for t in toks]
        cid = OCC3D_NUSCENES.names.index(name)
        rows.append([name, len(toks), sum(t in parked for t in toks),
                     round(float(np.median(disp)), 2) if disp else None, round(float(max(disp)), 2) if disp else None,
                     int((boxed == cid).sum()), int((loose == cid).sum())])
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--work-dir', default='work_dirs/bench_real_dynamic')
    p.add_argument('--realdata', default=None, help='folder of the real data (default ../shared/realdata)')
    p.add_argument('--profiles', nargs='+', default=['clean', 'default'], help='profiles of the real case')
    add_arguments(p, 'bench_real_dynamic')
    args = p.parse_args(argv)
    from shelfocc.core.classes import DYNAMIC_CLASSES
    from shelfocc.robustness import lidar_case
    from shelfocc.robustness.suite import run_suite
    from shelfocc.runs import run_labels
    if not lidar_case.available(args.realdata):
        print(f'error: {args.realdata or lidar_case.default_realdata()}: no real data', file=sys.stderr)
        return 2
    recorder = Recorder(args, argv)
    t0 = time.perf_counter()
    boxes = box_motion(args.realdata)
    print('annotated objects of the real-geometry keyframes (global frame, first to last keyframe)')
    print(f'{"class":22s} {"objects":>7s} {"parked":>6s} {"median move (m)":>15s} {"largest (m)":>11s} '
          f'{"points in a box":>15s} {"outside":>8s}')
    for r in boxes:
        print(f'{r[0]:22s} {r[1]:7d} {r[2]:6d} {"" if r[3] is None else f"{r[3]:.2f}":>15s} '
              f'{"" if r[4] is None else f"{r[4]:.2f}":>11s} {r[5]:15d} {r[6]:8d}')
    res = run_suite(os.path.abspath(args.work_dir), [], [], list(VARIANTS), real=True, real_profiles=args.profiles,
                    realdata=args.realdata, label_fn=run_labels, real_parked=True)
    dyn_names = list(DYNAMIC_CLASSES)
    head = ['case', 'variant', 'mIoU15', 'IoU', 'dynamic classes', 'dyn-in-free']
    present = sorted({c for case in res['cases'].values() for v in case['variants'].values()
                      for c, x in v['iou_15'].items() if c in dyn_names and x is not None})
    head += [f'{c} IoU (recall)' for c in present]
    rows = []
    for name, case in res['cases'].items():
        for v in VARIANTS:
            r = case['variants'][v]
            dyn = [r['iou_15'][c] for c in present if r['iou_15'].get(c) is not None]
            row = [name, v, 100 * r['miou_15'], 100 * r['iou'], 100 * float(np.mean(dyn)) if dyn else None,
                   100 * r['dyn_in_free'] if r['dyn_in_free'] is not None else None]
            row += [None if r['iou_15'].get(c) is None
                    else f'{100 * r["iou_15"][c]:.1f} ({100 * r["recall_15"][c]:.1f})' for c in present]
            rows.append(row)
    print(' | '.join(head))
    for row in rows:
        print(' | '.join(f'{x:.1f}' if isinstance(x, float) else ('n/a' if x is None else str(x)) for x in row))
    secs = time.perf_counter() - t0
    if not args.note:
        args.note = f'{secs / 60:.1f} min wall ({os.cpu_count()} cores)'
    recorder.save(dict(boxes=dict(head=['class', 'objects', 'parked', 'median move (m)', 'largest move (m)',
                                        'LiDAR points in a box', 'outside every box'], rows=boxes),
                       table=dict(head=head, rows=[[round(x, 1) if isinstance(x, float) else x for x in row]
                                                   for row in rows]),
                       cases=res['cases']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
