"""The label-quality robustness suite: one engine configuration, its ablations and the naive
baseline on every noise profile x layout of the simulated foundation model, and on real geometry.

Cases:

* ``<layout>/<profile>``: a synthetic sequence of the layout (:data:`~shelfocc.synthetic.profiles.LAYOUTS`;
  default 16 keyframes, 6 cameras, 225x400 maps), its caches re-simulated with the profile
  (:data:`~shelfocc.synthetic.profiles.FM_PROFILES`), scored against the sequence's Occ3D GT;
* ``real/<profile>``: the SurroundOcc LiDAR keyframes rendered into the nuScenes cameras
  (:mod:`.lidar_case`; ``clean`` is the render itself), scored against the LiDAR accumulation.

Every variant (:data:`shelfocc.labelgen.ablations.VARIANTS`) is the same base engine configuration
with the variant's overrides. Sequences, caches and label sets are cached under the work dir by
the hash of what made them, so a second run only re-scores.

Scores (official Occ3D protocol over the GT ``mask_camera``, one confusion matrix per case):
``miou_15``, ``miou_17``, ``iou`` (geometric, occupied vs free), ``occ_precision`` and
``occ_recall`` of occupied voxels, ``dyn_in_free`` (share of predicted dynamic-class voxels in
GT-free space, whole grid), per-class ``iou_15`` and ``recall_15``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.labelgen.config import config_hash, merge_overrides
from shelfocc.synthetic.config import fm_asdict

if TYPE_CHECKING:
    from shelfocc.labelgen.config import EngineConfig

#: ``label_fn(data_root, info_file, depth_root, semantic_root, out_dir, cfg, progress=False)`` ->
#: ``{'finished': [...], 'skipped': [...], 'failed': {...}}``: the package's ``run_labels``
LabelFn = Callable[..., dict]

logger = logging.getLogger(__name__)

SUITE_VERSION = '1'
DEFAULT_FRAMES = 16
DEFAULT_MAP_HW = (225, 400)
REAL_PROFILES = ('clean', 'default')


def _hash(obj: object) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=list).encode()).hexdigest()[:10]


def _jsonable(obj: object) -> object:
    return json.loads(json.dumps(obj, default=list))


@dataclasses.dataclass
class Case:
    name: str
    kind: str  #: 'synthetic' or 'real'
    layout: str
    profile: str
    data_root: str
    info_file: str
    depth_root: str
    semantic_root: str
    gt_root: str


# ---------------------------------------------------------------- inputs

def synthetic_sequence(work_dir: str, layout: str, frames: int = DEFAULT_FRAMES, map_hw: tuple = DEFAULT_MAP_HW,
                       progress: bool = False) -> tuple:
    """``(root, SyntheticConfig)`` of a layout's sequence (perfect caches and GT), generated once."""
    from shelfocc.synthetic.generator import GENERATOR_VERSION, generate
    from shelfocc.synthetic.profiles import layout_config
    h, w = map_hw
    cfg = layout_config(layout, num_frames=frames, map_hw=(h, w), image_hw=(2 * h, 2 * w), simulate_fm=False)
    key = _hash(dict(config=_jsonable(cfg.to_dict()), generator=GENERATOR_VERSION))
    root = os.path.join(work_dir, 'sequences', f'{layout}-{frames}f-{key}')
    generate(cfg, root, progress=progress)
    return root, cfg


def profile_caches(root: str, seed: int, profile: str, map_hw: tuple = DEFAULT_MAP_HW) -> tuple[str, str]:
    """``(depth_root, semantic_root)`` of a sequence's caches under a profile (for its maps of ``map_hw``:
    :func:`shelfocc.synthetic.profiles.at_map_size`), simulated once."""
    from shelfocc.fileio import write_json
    from shelfocc.synthetic.generator import resimulate_fm
    from shelfocc.synthetic.profiles import fm_profile
    fm = fm_profile(profile, map_hw)
    dst = os.path.join(root, 'fm', f'{profile}-{_hash(fm_asdict(fm))}')
    depth, sem = os.path.join(dst, 'depth'), os.path.join(dst, 'semantics')
    done = os.path.join(dst, 'done.json')
    if not os.path.isfile(done):
        n = resimulate_fm(root, fm, depth, sem, seed=seed, overwrite=True)
        write_json(done, dict(profile=profile, fm=_jsonable(fm_asdict(fm)), images=n))
    return depth, sem


def synthetic_cases(work_dir: str, layouts: Sequence[str], profiles: Sequence[str], frames: int = DEFAULT_FRAMES,
                    map_hw: tuple = DEFAULT_MAP_HW, log: Callable = print) -> list:
    """A :class:`Case` per layout x profile (sequences and caches made where missing)."""
    from shelfocc.synthetic.generator import INFO_STEM
    cases = []
    for layout in layouts:
        t0 = time.perf_counter()
        root, cfg = synthetic_sequence(work_dir, layout, frames, map_hw)
        log(f'  sequence {layout}: {root} ({time.perf_counter() - t0:.0f} s)')
        for profile in profiles:
            depth, sem = profile_caches(root, cfg.seed, profile, map_hw)
            cases.append(Case(f'{layout}/{profile}', 'synthetic', layout, profile, root,
                              os.path.join(root, 'infos', f'{INFO_STEM}.pkl'), depth, sem, os.path.join(root, 'gts')))
    return cases


def real_cases(work_dir: str, profiles: Sequence[str] = REAL_PROFILES, realdata: str | None = None,
               map_hw: tuple = DEFAULT_MAP_HW, log: Callable = print, parked_mean_pose: bool = False) -> list:
    """The real-geometry cases, or ``[]`` when ``../shared/realdata`` is absent; with ``parked_mean_pose`` the
    diagnostic variant (cases ``real_parked/<profile>``: every parked object at its mean pose, in GT and
    input alike; :func:`shelfocc.robustness.lidar_case.pin_parked_boxes`)."""
    from shelfocc.robustness import lidar_case
    from shelfocc.synthetic.profiles import fm_profile
    if not lidar_case.available(realdata):
        log(f'  real geometry: {realdata or lidar_case.default_realdata()} not present, skipped')
        return []
    fms = {p: fm_profile(p, map_hw) for p in profiles if p != 'clean'}
    key = lidar_case.case_hash(map_hw, profiles=fms) + ('-parked' if parked_mean_pose else '')
    t0 = time.perf_counter()
    out = lidar_case.build_lidar_case(os.path.join(work_dir, 'real', key), realdata, map_hw=map_hw, profiles=fms,
                                      parked_mean_pose=parked_mean_pose)
    log(f'  real geometry: {out["root"]} ({time.perf_counter() - t0:.0f} s)')
    cases = []
    for p in profiles:
        depth, sem = out['maps']['gt' if p == 'clean' else p]
        name = 'real_parked' if parked_mean_pose else 'real'
        cases.append(Case(f'{name}/{p}', 'real', 'surroundocc' + ('_parked' if parked_mean_pose else ''), p,
                          out['root'], out['info_file'], depth, sem, out['gt_root']))
    return cases


# ---------------------------------------------------------------- engine

def engine_config(variant: str, base_overrides: dict | None = None, config_file: str | None = None) -> EngineConfig:
    """The engine config of a variant: the base (file + overrides) with the variant's overrides."""
    from shelfocc.labelgen.ablations import VARIANTS
    from shelfocc.labelgen.config import build_config
    if variant not in VARIANTS:
        raise KeyError(f'unknown variant {variant!r}; known: {list(VARIANTS)}')
    return build_config(config_file, merge_overrides(base_overrides or {}, VARIANTS[variant][1]))


def run_engine(case: Case, cfg: EngineConfig, out_dir: str, label_fn: LabelFn | None = None) -> dict:
    """Label a case with ``cfg`` into ``out_dir`` (finished scenes of the same config are kept), through
    ``label_fn`` (default: the package's :func:`shelfocc.runs.run_labels`). Returns ``{'seconds', 'cached'}``.
    """
    if label_fn is None:
        from shelfocc.runs import run_labels as label_fn
    t0 = time.perf_counter()
    s = label_fn(case.data_root, case.info_file, case.depth_root, case.semantic_root, out_dir, cfg, progress=False)
    if s['failed']:
        raise RuntimeError(f'{case.name}: label engine failed: {s["failed"]}')
    return dict(seconds=time.perf_counter() - t0, cached=bool(s['skipped']) and not s['finished'])


def _portable(path: str | None) -> str | None:
    if path is None:
        return None
    rel = os.path.relpath(os.path.abspath(path), _repo())
    return os.path.basename(path) if rel.startswith('..') else rel


def _repo() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(here))))


# ---------------------------------------------------------------- scores

def score_labels(labels_dir: str, gt_root: str) -> dict:
    """Scores of a label set (see the module docstring), fractions in [0, 1] (None where undefined)."""
    from shelfocc.core.classes import EVAL15_CLASSES, OCC3D_CLASSES
    from shelfocc.core.metrics import drop_gt_classes
    from shelfocc.fileio import load_labels
    from shelfocc.labelgen.ablations import dynamic_in_free_share
    from shelfocc.scoring import evaluate_label_dirs, find_label_files, load_prediction
    res = evaluate_label_dirs(os.path.join(labels_dir, 'gts'), gt_root, progress=False)
    hist = np.asarray(res['confusion'], dtype=np.int64)
    occ = np.arange(hist.shape[0]) != hist.shape[0] - 1
    tp = hist[np.ix_(occ, occ)].sum()
    pred_occ, gt_occ = hist[:, occ].sum(), hist[occ, :].sum()
    h15 = drop_gt_classes(hist)
    recall = {}
    for c in EVAL15_CLASSES:
        i = OCC3D_CLASSES.index(c)
        n = h15[i].sum()
        recall[c] = float(h15[i, i] / n) if n else None
    n_free = n_dyn = 0
    for key, gt_path in find_label_files(gt_root).items():
        pred = load_prediction(os.path.join(labels_dir, 'gts', key[0], key[1], 'labels.npz'))
        a, b = dynamic_in_free_share(pred, load_labels(gt_path)['semantics'])
        n_free, n_dyn = n_free + a, n_dyn + b
    o = res['occ3d']
    return dict(miou_15=o['miou_15'], miou_17=o['miou_17'], iou=o['geo_iou'],
                occ_precision=float(tp / pred_occ) if pred_occ else None,
                occ_recall=float(tp / gt_occ) if gt_occ else None,
                dyn_in_free=n_free / n_dyn if n_dyn else None, iou_15=o['iou_15'], recall_15=recall,
                frames=res['num_frames'])


# ---------------------------------------------------------------- the suite

def run_suite(work_dir: str, profiles: Sequence[str], layouts: Sequence[str], variants: Sequence[str],
              frames: int = DEFAULT_FRAMES, map_hw: tuple = DEFAULT_MAP_HW, real: bool = True,
              real_profiles: Sequence[str] = REAL_PROFILES, realdata: str | None = None,
              config_file: str | None = None, base_overrides: dict | None = None, label_fn: LabelFn | None = None,
              log: Callable = print, real_parked: bool = False) -> dict:
    """Run every variant on every case; returns the JSON-ready results (see :func:`format_tables`).

    ``label_fn``: what labels a case (see :func:`run_engine`). ``real_parked``: also the diagnostic variant
    of the real-geometry case (:func:`real_cases`).
    """
    from shelfocc.labelgen.ablations import VARIANTS
    from shelfocc.synthetic.profiles import (
        FM_PROFILES,
        LAYOUT_DESCRIPTIONS,
        LAYOUTS,
        PROFILE_DESCRIPTIONS,
        validate_all,
    )
    validate_all()
    for name, known, what in ((profiles, FM_PROFILES, 'profile'), (layouts, LAYOUTS, 'layout'),
                              (variants, VARIANTS, 'variant'), (real_profiles, FM_PROFILES, 'real profile')):
        bad = [n for n in name if n not in known]
        if bad:
            raise KeyError(f'unknown {what}(s) {bad}; known: {list(known)}')
    t_start = time.perf_counter()
    log('[1/3] inputs')
    cases = synthetic_cases(work_dir, layouts, profiles, frames, map_hw, log=log)
    if real:
        cases += real_cases(work_dir, real_profiles, realdata, map_hw, log=log)
        if real_parked:
            cases += real_cases(work_dir, real_profiles, realdata, map_hw, log=log, parked_mean_pose=True)
    cfgs = {v: engine_config(v, base_overrides, config_file) for v in variants}
    base = engine_config('full', base_overrides, config_file)
    t_inputs = time.perf_counter() - t_start
    log(f'[2/3] {len(cases)} cases x {len(variants)} variants, base engine config {config_hash(base)}')
    out_cases = {}
    for case in cases:
        rows = {}
        for v in variants:
            cfg = cfgs[v]
            chash = config_hash(cfg)
            dst = os.path.join(work_dir, 'labels', case.name.replace('/', '__') + '-' + _hash(
                [case.data_root, case.depth_root]), f'{v}-{chash}')
            run = run_engine(case, cfg, dst, label_fn)
            r = score_labels(dst, case.gt_root)
            r.update(seconds=round(run['seconds'], 2), cached=run['cached'], config_hash=chash)
            rows[v] = r
            log(f'      {case.name:28s} {v:15s} {run["seconds"]:6.1f} s{" (cached)" if run["cached"] else ""}'
                f'  mIoU15 {_pct(r["miou_15"])}  IoU {_pct(r["iou"])}')
        out_cases[case.name] = dict(kind=case.kind, layout=case.layout, profile=case.profile, variants=rows)
    from shelfocc.synthetic.profiles import fm_profile
    return dict(
        suite_version=SUITE_VERSION, frames=frames, map_hw=list(map_hw), cameras=6,
        engine_config_hash=config_hash(base), engine_config=_jsonable(base.to_dict()),
        engine_overrides=_jsonable(base_overrides or {}), engine_config_file=_portable(config_file),
        variants={v: VARIANTS[v][0] for v in variants},
        profiles={p: dict(description=PROFILE_DESCRIPTIONS[p], overrides=_jsonable(FM_PROFILES[p]),
                          fm=_jsonable(fm_asdict(fm_profile(p, map_hw))))
                  for p in sorted(set(profiles) | (set(real_profiles) if real else set()),
                                  key=list(FM_PROFILES).index)},
        layouts={k: dict(description=LAYOUT_DESCRIPTIONS[k], overrides=_jsonable(LAYOUTS[k])) for k in layouts},
        cases=out_cases, summary=summarize(out_cases),
        seconds=dict(inputs=round(t_inputs, 1), total=round(time.perf_counter() - t_start, 1)))


def summarize(cases: dict) -> dict:
    """Per case: full minus naive, the best other variant, whether full beats every other variant;
    means over the synthetic cases per variant."""
    per_case = {}
    for name, c in cases.items():
        rows = c['variants']
        if 'full' not in rows:
            continue
        f = rows['full']
        others = {v: r for v, r in rows.items() if v != 'full'}
        entry = dict(full_miou_15=f['miou_15'], full_iou=f['iou'])
        if 'naive' in rows:
            entry['full_minus_naive_miou_15'] = _diff(f['miou_15'], rows['naive']['miou_15'])
            entry['full_minus_naive_iou'] = _diff(f['iou'], rows['naive']['iou'])
        if others:
            best = max(others, key=lambda v: _num(others[v]['miou_15']))
            entry['best_other'] = best
            entry['best_other_miou_15'] = others[best]['miou_15']
            entry['full_beats_all'] = all(_num(f['miou_15']) > _num(r['miou_15']) and _num(f['iou']) > _num(r['iou'])
                                          for r in others.values())
            entry['beaten_by'] = [v for v, r in others.items()
                                  if _num(r['miou_15']) >= _num(f['miou_15']) or _num(r['iou']) >= _num(f['iou'])]
        per_case[name] = entry
    means = {}
    syn = [c for c in cases.values() if c['kind'] == 'synthetic']
    for v in (syn[0]['variants'] if syn else {}):
        vals = [c['variants'][v] for c in syn if v in c['variants']]
        means[v] = {k: float(np.mean([_num(r[k]) for r in vals])) for k in
                    ('miou_15', 'iou', 'occ_precision', 'occ_recall', 'dyn_in_free')}
    return dict(per_case=per_case, synthetic_means=means)


def _num(v: float | None) -> float:
    return float('nan') if v is None else float(v)


def _diff(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else float(a) - float(b)


def _pct(v: float | None) -> str:
    return '  n/a' if v is None or v != v else f'{100 * v:5.1f}'


SHORT = {'barrier': 'barr', 'bicycle': 'bicy', 'bus': 'bus', 'car': 'car', 'construction_vehicle': 'cveh',
         'motorcycle': 'moto', 'pedestrian': 'ped', 'traffic_cone': 'cone', 'trailer': 'trai', 'truck': 'truck',
         'driveable_surface': 'road', 'sidewalk': 'side', 'terrain': 'terr', 'manmade': 'manm',
         'vegetation': 'veg'}


def format_tables(results: dict) -> str:
    """Markdown: the full table (one row per case and variant) and the per-case summary."""
    from shelfocc.core.classes import EVAL15_CLASSES
    head = ['case', 'variant', 'mIoU15', 'IoU', 'prec', 'rec', 'dyn-free']
    head += [SHORT.get(c, c[:5]) for c in EVAL15_CLASSES]
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for name, c in results['cases'].items():
        for v, r in c['variants'].items():
            cells = [name, v, _pct(r['miou_15']), _pct(r['iou']), _pct(r['occ_precision']), _pct(r['occ_recall']),
                     _pct(r['dyn_in_free'])] + [_pct(r['iou_15'].get(k)) for k in EVAL15_CLASSES]
            lines.append('| ' + ' | '.join(cells) + ' |')
    s = results['summary']
    lines += ['', '| case | full mIoU15 | full IoU | full - naive mIoU15 | full - naive IoU | best other '
              '(mIoU15) | full beats all |', '|---|---|---|---|---|---|---|']
    for name, e in s['per_case'].items():
        dm, di = e.get('full_minus_naive_miou_15'), e.get('full_minus_naive_iou')
        lines.append(f'| {name} | {_pct(e["full_miou_15"])} | {_pct(e["full_iou"])} | '
                     f'{"n/a" if dm is None else f"{100 * dm:+.1f}"} | {"n/a" if di is None else f"{100 * di:+.1f}"} | '
                     f'{e.get("best_other", "-")} ({_pct(e.get("best_other_miou_15"))}) | '
                     f'{"yes" if e.get("full_beats_all") else "no: " + ", ".join(e.get("beaten_by", []))} |')
    if s['synthetic_means']:
        lines += ['', '| variant (mean over synthetic cases) | mIoU15 | IoU | prec | rec | dyn-free |',
                  '|---|---|---|---|---|---|']
        for v, m in s['synthetic_means'].items():
            lines.append(f'| {v} | {_pct(m["miou_15"])} | {_pct(m["iou"])} | {_pct(m["occ_precision"])} | '
                         f'{_pct(m["occ_recall"])} | {_pct(m["dyn_in_free"])} |')
    return '\n'.join(lines)
