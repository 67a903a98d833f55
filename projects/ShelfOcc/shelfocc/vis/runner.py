"""Rendering label folders to PNG files (the engine behind ``tools/visualize_labels.py``)."""
from __future__ import annotations

import logging
import os
from collections.abc import Iterable

from tqdm import tqdm

from shelfocc.fileio import InputError, load_labels
from shelfocc.fileio.paths import find_label_files
from shelfocc.vis.compose import save_png
from shelfocc.vis.figures import frame_figures

logger = logging.getLogger(__name__)


def visualize_label_dirs(labels_root: str, out_dir: str, gt_root: str | None = None,
                         tokens: Iterable[str] | None = None,
                         max_frames: int | None = None, scale: int = 2, with_3d: bool = True,
                         progress: bool = True) -> list:
    """Write the figures of every frame of an Occ3D-layout folder.

    Args:
        labels_root: ``<root>/<scene>/<token>/labels.npz`` (or a root with ``gts/``).
        out_dir: PNGs go to ``<out_dir>/<scene>/<token>_<figure>.png`` with figures ``bev``,
            ``mask``, ``3d`` and, when ``gt_root`` has the frame, ``compare``.
        gt_root: optional GT folder of the same layout.
        tokens: only these sample tokens (an unknown token is an :class:`InputError`).
        max_frames: at most this many frames (in scene/token order).

    Returns:
        The written paths.
    """
    files = find_label_files(labels_root)
    keys = sorted(files)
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
    for scene, token in tqdm(keys, desc='render', disable=not progress, unit='frame'):
        labels = load_labels(files[(scene, token)])
        gt = None
        if gt_root:
            if (scene, token) in gt_files:
                gt = load_labels(gt_files[(scene, token)])
            else:
                logger.warning('%s/%s: no GT frame in %s, no comparison figure', scene, token, gt_root)
        for name, img in frame_figures(labels, gt, scale=scale, with_3d=with_3d).items():
            path = os.path.join(out_dir, scene, f'{token}_{name}.png')
            save_png(path, img)
            written.append(path)
    return written
