"""Offline evaluation of Occ3D-layout label folders (the engine behind ``tools/eval_labels.py``).

A label root holds ``<root>/<scene_name>/<token>/labels.npz`` (a root with a ``gts/`` folder is
accepted too). Every GT frame that has a prediction is scored with the official Occ3D protocol over
the **GT** ``mask_camera`` (:mod:`shelfocc.core.metrics`) and, when an info file gives the ego poses,
with RayIoU (:mod:`shelfocc.core.rayiou`). Importable so that demos call it without a subprocess::

    from shelfocc.scoring import evaluate_label_dirs, format_results
    res = evaluate_label_dirs('outputs/shelfocc/v1', 'data/occ3d/gts')
    print(format_results(res))
"""
from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterable

import numpy as np
from tqdm import tqdm

from shelfocc.core.classes import NUM_CLASSES, OCC3D_NUSCENES, ClassSet
from shelfocc.core.metrics import format_occ3d_table, occ3d_confusion, occ3d_scores, sum_confusions
from shelfocc.core.occ3d_io import LABEL_KEYS, OCC3D_SHAPE
from shelfocc.core.rayiou import (
    format_rayiou_table,
    ray_origins_from_infos,
    rayiou_counts,
    rayiou_scores,
    sum_ray_counts,
)
from shelfocc.fileio import NPZ_ERRORS, InputError, load_json, load_labels, write_json
from shelfocc.fileio.infos import load_infos
from shelfocc.fileio.paths import find_label_files

logger = logging.getLogger(__name__)

LABEL_KEYS_SET = set(LABEL_KEYS)


def load_prediction(path: str, shape: tuple = OCC3D_SHAPE, num_classes: int = NUM_CLASSES) -> np.ndarray:
    """``(200, 200, 16) uint8`` predicted labels of a ``labels.npz`` (``shape``, labels below
    ``num_classes``, for another grid or class list).

    A full Occ3D file (``semantics``, ``mask_lidar``, ``mask_camera``) is read with
    :func:`shelfocc.fileio.load_labels`; a network prediction holding only ``semantics`` (or ``pred``,
    as SparseOcc/FlashOcc save them) is accepted too and checked for shape, dtype and range.
    Raises :class:`InputError` naming the file.
    """
    try:
        with np.load(path) as z:
            keys = set(z.files)
            key = 'semantics' if 'semantics' in keys else 'pred' if 'pred' in keys else None
            sem = z[key] if key is not None and not LABEL_KEYS_SET <= keys else None
    except FileNotFoundError:
        raise InputError(f'{path}: prediction file not found') from None
    except NPZ_ERRORS as e:
        raise InputError(f'{path}: unreadable prediction file ({e})') from None
    if LABEL_KEYS_SET <= keys:
        return load_labels(path, tuple(shape), num_classes)['semantics']
    if key is None:
        raise InputError(f'{path}: no "semantics" (or "pred") array (has {sorted(keys)})')
    if sem.shape != tuple(shape) or not np.issubdtype(sem.dtype, np.integer):
        raise InputError(f'{path}: {key} must be integer {tuple(shape)}, got {sem.dtype} {sem.shape}')
    if sem.size and (sem.min() < 0 or sem.max() >= num_classes):
        raise InputError(f'{path}: {key} has labels outside 0..{num_classes - 1} (max {sem.max()})')
    return sem.astype(np.uint8)


def target_from_meta(path: str) -> tuple[ClassSet, tuple]:
    """``(class list, grid shape)`` a label set's ``meta.json`` records (its ``classes`` and ``grid``);
    :class:`InputError` naming the file when they are missing or invalid (sets of older versions hold
    Occ3D-nuScenes labels: evaluate them without it)."""
    meta = load_json(path, 'label set meta.json')
    try:
        c, g = meta['classes'], meta['grid']
        return (ClassSet(c['name'], tuple(c['names']), c['free'], tuple(c.get('dynamic', ())),
                         tuple(c.get('averaged', ()))), tuple(int(v) for v in g['shape']))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f'{path}: no valid "classes" / "grid" record ({e}); label sets of older versions '
                         'hold Occ3D-nuScenes labels') from None


def _nan_to_none(obj):
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {(format(k, 'g') if isinstance(k, float) else k): _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    return obj


def evaluate_label_dirs(pred_root: str, gt_root: str, *, info_file: str | None = None,
                        rayiou: bool = False, allow_missing: bool = False, tokens: Iterable[str] | None = None,
                        progress: bool = True, json_ready: bool = True, class_set: ClassSet = OCC3D_NUSCENES,
                        grid_shape: tuple = OCC3D_SHAPE) -> dict:
    """Score the predicted label folder against the GT folder.

    Args:
        pred_root, gt_root: Occ3D-layout roots (or roots with a ``gts/`` folder).
        info_file: v2 info pickle with ``scene_name``, ``token``, ``timestamp``, ``ego2global`` and
            ``lidar_points.lidar2ego`` for every evaluated frame's scene; needed for RayIoU.
        rayiou: also compute RayIoU (requires ``info_file``).
        allow_missing: score only the GT frames that have a prediction; otherwise a missing
            prediction is an :class:`InputError` listing them.
        tokens: optional iterable of sample tokens to restrict the evaluation to.
        progress: show a tqdm bar.
        json_ready: NaN scores become ``None`` (strict JSON); False keeps them NaN, as
            :func:`~shelfocc.core.metrics.format_occ3d_table` wants them.
        class_set: the labels' class list (e.g. ``shelfocc.core.classes.OCC3D_WAYMO``): the confusion
            matrix is its ``num_classes`` square and the scores follow it (RayIoU: Occ3D-nuScenes only).
        grid_shape: ``(X, Y, Z)`` of every label file.

    Returns:
        A dict: ``num_frames``, ``missing`` (list of ``scene/token``), ``occ3d``
        (:func:`~shelfocc.core.metrics.occ3d_scores`), ``confusion`` (18 x 18 list) and, with
        RayIoU, ``rayiou`` (:func:`~shelfocc.core.rayiou.rayiou_scores`) and ``ray_counts``.
    """
    if rayiou and not info_file:
        raise InputError('RayIoU needs --info-file (ego poses and LiDAR calibration of every frame)')
    if rayiou and (class_set.names != OCC3D_NUSCENES.names or tuple(grid_shape) != OCC3D_SHAPE):
        raise InputError(f'RayIoU is implemented for the Occ3D-nuScenes grid and classes only, not {class_set.name}')
    gt_files = find_label_files(gt_root)
    pred_files = find_label_files(pred_root)
    if tokens is not None:
        wanted = set(tokens)
        gt_files = {k: v for k, v in gt_files.items() if k[1] in wanted}
        unknown = wanted - {k[1] for k in gt_files}
        if unknown:
            raise InputError(f'{gt_root}: requested tokens without GT: {sorted(unknown)[:10]}')
    missing = sorted(k for k in gt_files if k not in pred_files)
    if missing and not allow_missing:
        shown = ', '.join(f'{s}/{t}' for s, t in missing[:10])
        raise InputError(f'{pred_root}: {len(missing)} of {len(gt_files)} GT frames have no prediction '
                         f'({shown}{", ..." if len(missing) > 10 else ""}); pass --allow-missing to '
                         'score the others')
    keys = sorted(k for k in gt_files if k in pred_files)
    if not keys:
        raise InputError(f'{pred_root}: no prediction matches a GT frame of {gt_root}')
    extra = len([k for k in pred_files if k not in gt_files])
    if extra:
        logger.info('%d predicted frames have no GT and are ignored', extra)

    origins = None
    if rayiou:
        infos = load_infos(info_file)[1]
        try:
            origins = ray_origins_from_infos(infos)
        except (KeyError, ValueError) as e:
            raise InputError(f'{info_file}: {str(e).strip(chr(34))}') from None
        lacking = [f'{s}/{t}' for s, t in keys if t not in origins]
        if lacking:
            raise InputError(f'{info_file}: no info for {len(lacking)} evaluated frames '
                             f'({", ".join(lacking[:10])})')

    confusions, ray_records = [], []
    for scene, token in tqdm(keys, desc='eval', disable=not progress, unit='frame'):
        gt = load_labels(gt_files[(scene, token)], tuple(grid_shape), class_set.num_classes)
        pred = load_prediction(pred_files[(scene, token)], grid_shape, class_set.num_classes)
        confusions.append(occ3d_confusion(gt['semantics'], pred, gt['mask_camera'], class_set.num_classes))
        if origins is not None:
            ray_records.append(rayiou_counts(pred, gt['semantics'], origins[token]))

    hist = sum_confusions(confusions)
    result = {
        'pred_root': os.path.abspath(pred_root), 'gt_root': os.path.abspath(gt_root),
        'num_frames': len(keys), 'missing': [f'{s}/{t}' for s, t in missing],
        'occ3d': occ3d_scores(hist, class_set=class_set), 'confusion': hist.tolist(),
    }
    if origins is not None:
        counts = sum_ray_counts(ray_records)
        result['rayiou'] = rayiou_scores(counts)
        result['ray_counts'] = counts.tolist()
    return _nan_to_none(result) if json_ready else result


def format_results(result: dict) -> str:
    """Tables (percentages) of an :func:`evaluate_label_dirs` result."""
    def back(obj):  # None -> NaN for the formatters
        if obj is None:
            return float('nan')
        if isinstance(obj, dict):
            return {k: back(v) for k, v in obj.items()}
        return obj

    parts = [format_occ3d_table(back(result['occ3d']), num_frames=result['num_frames'])]
    if result['missing']:
        parts.append(f'({len(result["missing"])} GT frames without a prediction were skipped)')
    if 'rayiou' in result:
        parts.append(format_rayiou_table(back(result['rayiou'])))
    return '\n\n'.join(parts)


def save_results(path: str, result: dict) -> None:
    """Write a result dict as JSON (atomically)."""
    write_json(path, result)
