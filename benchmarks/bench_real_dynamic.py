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
   real cameras would see it: mIoU15, the mean IoU over the dynamic classes present, dyn-in-free, the share of
   the dynamic-class false positives that touch a GT voxel of their class (a surface one voxel too thick, not
   an object in the wrong place), and the IoU and recall of each dynamic class;
3. the row ``motion_split_oracle``: the motion split with its decisions replaced by the annotations'
   (``shelfocc.robustness.motion_oracle``: an object is stationary when its points lie in a parked object's
   box). Against ``motion_split`` it measures what the split's decisions cost; against ``full`` what fusing
   the truly parked objects over the sequence costs.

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
#: the motion split with the annotations' decisions (shelfocc.robustness.motion_oracle): a row of its own
ORACLE = 'motion_split_oracle'


def shell_share(labels_dir: str, gt_root: str) -> float | None:
    """Of the visible voxels a label set gives a dynamic class that the GT does not give them (its false
    positives), the share that touch (26-neighbourhood) a GT voxel of that class: a surface one voxel too
    thick rather than an object in the wrong place. None without false positives."""
    from scipy.ndimage import binary_dilation

    from shelfocc.core.classes import DYNAMIC_CLASSES, OCC3D_CLASSES
    from shelfocc.fileio import load_labels
    from shelfocc.scoring import find_label_files, load_prediction
    near = fp = 0
    cube = np.ones((3, 3, 3), bool)
    for key, gt_path in find_label_files(gt_root).items():
        pred = load_prediction(os.path.join(labels_dir, 'gts', key[0], key[1], 'labels.npz'))
        gt = load_labels(gt_path)
        seen, sem = gt['mask_camera'].astype(bool), gt['semantics']
        for c in DYNAMIC_CLASSES:
            ci = OCC3D_CLASSES.index(c)
            wrong = (pred == ci) & (sem != ci) & seen
            if wrong.any():
                fp += int(wrong.sum())
                near += int((wrong & binary_dilation(sem == ci, cube)).sum())
    return near / fp if fp else None


def oracle_labels(case, out_dir: str, realdata: str | None) -> dict:
    """Label ``case`` with the ``motion_split`` configuration, the split's decisions replaced by the annotations'
    (:class:`~shelfocc.robustness.motion_oracle.ParkedOracle`), into ``out_dir`` (relabelled on every run, a few
    seconds); returns :func:`shelfocc.robustness.suite.score_labels`'s scores and the split's counts."""
    import shutil

    from shelfocc.fileio.infos import group_scenes, load_infos
    from shelfocc.labelgen.labeler import SceneLabeler
    from shelfocc.robustness.lidar_case import load_keyframes
    from shelfocc.robustness.motion_oracle import ParkedOracle
    from shelfocc.robustness.suite import engine_config, score_labels
    from shelfocc.runs.labels import label_scene
    cfg = engine_config('motion_split')
    shutil.rmtree(out_dir, ignore_errors=True)
    t0 = time.perf_counter()
    keyframes = load_keyframes(realdata)
    counts = {}
    for scene, frames in group_scenes(load_infos(case.info_file)[1], case.data_root, where=case.info_file).items():
        labeler = SceneLabeler(cfg, case.depth_root, case.semantic_root)
        labeler.stationary_oracle = ParkedOracle(keyframes)
        stats = label_scene(cfg, case.depth_root, case.semantic_root, out_dir, scene, frames, labeler=labeler)
        first = next(iter(stats.values()), {})  # the split's counts are the sequence's, in every frame's stats
        counts = {k: first[k] for k in ('motion_instances', 'motion_stationary', 'motion_oracle_agrees')
                  if k in first}
    r = score_labels(out_dir, case.gt_root)
    r.update(seconds=round(time.perf_counter() - t0, 2), cached=False, **counts,
             dyn_fp_shell=shell_share(out_dir, case.gt_root))
    return r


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
    from shelfocc.labelgen.config import config_hash
    from shelfocc.robustness import lidar_case
    from shelfocc.robustness.suite import real_cases, run_suite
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
    dirs = {}

    def label_fn(data_root, info_file, depth_root, semantic_root, out_dir, cfg, **kw):
        dirs[data_root, depth_root, config_hash(cfg)] = out_dir  # for the false positives' shell share
        return run_labels(data_root, info_file, depth_root, semantic_root, out_dir, cfg, **kw)
    res = run_suite(os.path.abspath(args.work_dir), [], [], list(VARIANTS), real=True, real_profiles=args.profiles,
                    realdata=args.realdata, label_fn=label_fn, real_parked=True)
    for parked in (False, True):  # the oracle rows, on the cases run_suite built (found in its work dir)
        for case in real_cases(os.path.abspath(args.work_dir), args.profiles, args.realdata, log=lambda *a: None,
                               parked_mean_pose=parked):
            out = os.path.join(os.path.abspath(args.work_dir), 'labels', case.name.replace('/', '__') + '-' + ORACLE)
            for r in res['cases'][case.name]['variants'].values():
                r['dyn_fp_shell'] = shell_share(dirs[case.data_root, case.depth_root, r['config_hash']], case.gt_root)
            r = res['cases'][case.name]['variants'][ORACLE] = oracle_labels(case, out, args.realdata)
            print(f'      {case.name:28s} {ORACLE:20s} {r["seconds"]:6.1f} s  mIoU15 {100 * r["miou_15"]:5.1f}  '
                  f'IoU {100 * r["iou"]:5.1f}  stationary {r.get("motion_stationary")} of '
                  f'{r.get("motion_instances")} objects, {r.get("motion_oracle_agrees")} as the split decides')
    dyn_names = list(DYNAMIC_CLASSES)
    head = ['case', 'variant', 'mIoU15', 'IoU', 'dynamic classes', 'dyn-in-free', 'dyn FP one voxel off']
    present = sorted({c for case in res['cases'].values() for v in case['variants'].values()
                      for c, x in v['iou_15'].items() if c in dyn_names and x is not None})
    head += [f'{c} IoU (recall)' for c in present]
    rows = []
    for name, case in res['cases'].items():
        for v in VARIANTS + (ORACLE,):
            r = case['variants'][v]
            dyn = [r['iou_15'][c] for c in present if r['iou_15'].get(c) is not None]
            row = [name, v, 100 * r['miou_15'], 100 * r['iou'], 100 * float(np.mean(dyn)) if dyn else None,
                   100 * r['dyn_in_free'] if r['dyn_in_free'] is not None else None,
                   100 * r['dyn_fp_shell'] if r.get('dyn_fp_shell') is not None else None]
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
