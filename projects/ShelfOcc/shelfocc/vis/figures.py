"""The figures of ``tools/visualize_labels.py``, one dict of BGR images per frame."""
from __future__ import annotations

import numpy as np

from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
from shelfocc.vis.bev import render_bev, render_diff, render_mask_overlay
from shelfocc.vis.compose import class_legend, diff_legend, hstack, titled, with_legend
from shelfocc.vis.voxel3d import render_voxels_3d


def comparison_figure(gt: dict, labels: dict, scale: int = 2, full: bool = False) -> np.ndarray:
    """GT | labels | difference map, inside the GT ``mask_camera`` (``full``: BEVs of all voxels).

    Args:
        gt, labels: Occ3D label dicts (``semantics``, ``mask_camera``; ``(X, Y, Z)`` arrays).

    Returns:
        BGR image with titles (frame mIoU / geometric IoU of the labels) and legends.
    """
    mask = gt['mask_camera'].astype(bool)
    shown = None if full else mask
    s = occ3d_scores(occ3d_confusion(gt['semantics'], labels['semantics'], mask))
    diff, counts = render_diff(gt['semantics'], labels['semantics'], mask, scale)
    panels = [titled(render_bev(gt['semantics'], shown, scale), 'GT' + ('' if full else ' (camera mask)')),
              titled(render_bev(labels['semantics'], shown, scale),
                     f'labels: mIoU {100 * s["miou_17"]:.1f} / {100 * s["miou_15"]:.1f}(15), '
                     f'IoU {100 * s["geo_iou"]:.1f}'),
              titled(diff, 'difference (top voxel per column)')]
    fig = hstack(panels)
    fig = with_legend(fig, diff_legend(fig.shape[1], counts))
    return with_legend(fig, class_legend(fig.shape[1]))


def frame_figures(labels: dict, gt: dict | None = None, grid: VoxelGrid = OCC3D_GRID,
                  scale: int = 2, with_3d: bool = True, image_hw: tuple[int, int] = (720, 960)) -> dict:
    """All figures of one frame: ``{'bev', 'mask', '3d', 'compare'}`` (``3d`` only with
    ``with_3d``, ``compare`` only with ``gt``)."""
    sem = labels['semantics']
    bev = titled(render_bev(sem, scale=scale, draw_ego=True), 'labels: BEV (top voxel, shaded by height)')
    out = {'bev': with_legend(bev, class_legend(bev.shape[1]))}
    out['mask'] = titled(render_mask_overlay(sem, labels['mask_camera'], scale),
                         'labels with mask_camera (outside dimmed)')
    if with_3d:
        out['3d'] = titled(render_voxels_3d(sem, grid, image_hw=image_hw), 'labels: 3D')
    if gt is not None:
        out['compare'] = comparison_figure(gt, labels, scale)
    return out
