"""Rendering label folders to PNG files (the engine behind ``tools/visualize_labels.py``)."""
from __future__ import annotations

import logging
import os
from collections.abc import Iterable

from tqdm import tqdm

from shelfocc.core.classes import OCC3D_NUSCENES, ClassSet
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.sequences import group_by_scene
from shelfocc.fileio import InputError, load_json, load_labels
from shelfocc.fileio.infos import load_infos
from shelfocc.fileio.paths import LABELS_SUBDIR, find_label_files
from shelfocc.scoring import target_from_meta
from shelfocc.vis.compose import save_png
from shelfocc.vis.figures import frame_figures

logger = logging.getLogger(__name__)

#: The info file a label-set root written by the engine holds beside its ``gts/``.
LABEL_SET_INFOS = 'shelfocc_infos.pkl'


def frame_indices(info_file: str) -> dict:
    """``{(scene_name, token): index of the frame in its scene, in time order}`` of an info file."""
    _, infos = load_infos(info_file)
    return {(f['scene_name'], f['token']): k for seq in group_by_scene(infos).values()
            for k, f in enumerate(seq)}


def _label_set_file(labels_root: str, name: str) -> str | None:
    """``name`` in the label set ``labels_root`` belongs to (the root or the folder above its ``gts/``)."""
    root = os.path.abspath(labels_root)
    for folder in (root, os.path.dirname(root) if os.path.basename(root) == LABELS_SUBDIR else None):
        if folder and os.path.isfile(os.path.join(folder, name)):
            return os.path.join(folder, name)
    return None


def _default_info_file(labels_root: str) -> str | None:
    """``shelfocc_infos.pkl`` of the label set ``labels_root`` belongs to, when there is one."""
    return _label_set_file(labels_root, LABEL_SET_INFOS)


def label_set_target(labels_root: str, meta_file: str | None = None) -> tuple[ClassSet, VoxelGrid]:
    """``(class list, grid)`` of a label folder: those its ``meta.json`` records (``meta_file``, else the
    label set's own beside its ``gts/``), else Occ3D-nuScenes'. :class:`InputError` names a
    ``meta.json`` without a valid record."""
    meta_file = meta_file or _label_set_file(labels_root, 'meta.json')
    if meta_file is None:
        return OCC3D_NUSCENES, OCC3D_GRID
    class_set, shape = target_from_meta(meta_file)
    g = load_json(meta_file, 'label set meta.json')['grid']
    try:
        grid = VoxelGrid(tuple(float(v) for v in g['pc_range']), float(g['voxel_size']))
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f'{meta_file}: invalid "grid" record ({e})') from None
    if grid.shape != shape:
        raise InputError(f'{meta_file}: grid shape {list(shape)} != the shape of its pc_range / voxel_size '
                         f'{list(grid.shape)}')
    return class_set, grid


def visualize_label_dirs(labels_root: str, out_dir: str, gt_root: str | None = None,
                         tokens: Iterable[str] | None = None,
                         max_frames: int | None = None, scale: int = 2, with_3d: bool = True,
                         progress: bool = True, info_file: str | None = None, failed: dict | None = None,
                         class_set: ClassSet | None = None, grid: VoxelGrid | None = None) -> list:
    """Write the figures of every frame of an Occ3D-layout folder.

    Args:
        labels_root: ``<root>/<scene>/<token>/labels.npz`` (or a root with ``gts/``).
        out_dir: PNGs go to ``<out_dir>/<scene>/<frame>_<token>_<figure>.png`` (``<frame>``: the
            frame's index in its scene in time order, 3 digits) with figures ``bev``, ``mask``,
            ``3d`` and, when ``gt_root`` has the frame, ``compare``. Without frame order (no info
            file) the names are ``<token>_<figure>.png``.
        gt_root: optional GT folder of the same layout.
        tokens: only these sample tokens (an unknown token is an :class:`InputError`).
        max_frames: at most this many frames (in scene and time order; token order without infos).
        info_file: infos giving the frame order; default the ``shelfocc_infos.pkl`` of the label set
            (beside its ``gts/``) when present.
        failed: None (a frame whose label file is damaged raises :class:`InputError`), or a dict that
            receives ``{'<scene>/<token>': message}`` of each such frame while the others are rendered.
        class_set, grid: the labels' class list (colours, legend, free label) and grid; default
            :func:`label_set_target` of ``labels_root`` (the label set's ``meta.json``, else
            Occ3D-nuScenes). Labels of another shape or with ids outside the list are refused by name.

    Returns:
        The written paths.
    """
    if class_set is None or grid is None:
        own_classes, own_grid = label_set_target(labels_root)
        class_set, grid = class_set or own_classes, grid or own_grid
    bad: dict = {}
    files = find_label_files(labels_root, bad=None if failed is None else bad)
    info_file = info_file or _default_info_file(labels_root)
    index = frame_indices(info_file) if info_file else {}
    keys = sorted(files, key=lambda k: (k[0], index.get(k, -1), k[1]))
    if tokens is not None:
        wanted = list(tokens)
        have = {t for _, t in keys}
        unknown = [t for t in wanted if t not in have]
        if unknown:
            raise InputError(f'{labels_root}: no labels for tokens {unknown[:10]}')
        keys = [k for k in keys if k[1] in set(wanted)]
    if max_frames is not None:
        keys = keys[:max_frames]
    gt_files = find_label_files(gt_root) if gt_root else {}
    written = []
    if failed is not None:
        failed.update({f'{s}/{t}': msg for (s, t), msg in bad.items() if tokens is None or t in set(tokens)})
    for scene, token in tqdm(keys, desc='render', disable=not progress, unit='frame'):
        try:
            labels = load_labels(files[(scene, token)], grid.shape, class_set.num_classes)
            gt = None
            if gt_root:
                if (scene, token) in gt_files:
                    gt = load_labels(gt_files[(scene, token)], grid.shape, class_set.num_classes)
                else:
                    logger.warning('%s/%s: no GT frame in %s, no comparison figure', scene, token, gt_root)
        except InputError as e:
            if failed is None:
                raise
            failed[f'{scene}/{token}'] = str(e)
            continue
        for name, img in frame_figures(labels, gt, grid, scale=scale, with_3d=with_3d,
                                        class_set=class_set).items():
            stem = f'{index[(scene, token)]:03d}_{token}' if (scene, token) in index else token
            path = os.path.join(out_dir, scene, f'{stem}_{name}.png')
            save_png(path, img)
            written.append(path)
    return written
