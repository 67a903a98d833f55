"""The figures of ``tools/visualize_labels.py`` (one dict of BGR images per frame) and of the
training hooks (titled panels with a class legend)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from shelfocc.core.classes import OCC3D_NUSCENES, ClassSet
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
from shelfocc.vis.bev import render_bev, render_diff, render_mask_overlay
from shelfocc.vis.compose import class_legend, diff_legend, hstack, legend, titled, with_legend
from shelfocc.vis.voxel3d import render_voxels_3d


def comparison_figure(gt: dict, labels: dict, scale: int = 2, full: bool = False,
                      class_set: ClassSet | None = None) -> np.ndarray:
    """GT | labels | difference map, inside the GT ``mask_camera`` (``full``: BEVs of all voxels).

    Args:
        gt, labels: Occ3D label dicts (``semantics``, ``mask_camera``; ``(X, Y, Z)`` arrays).
        class_set: their class list (default Occ3D-nuScenes): colours, free label and scores follow it.

    Returns:
        BGR image with titles (frame mIoU / geometric IoU of the labels: Occ3D-nuScenes' 17- and
        15-class means, another list's own mean) and legends.
    """
    cs = class_set or OCC3D_NUSCENES
    mask = gt['mask_camera'].astype(bool)
    shown = None if full else mask
    s = occ3d_scores(occ3d_confusion(gt['semantics'], labels['semantics'], mask, cs.num_classes), class_set=cs)
    miou = (f'{100 * s["miou_17"]:.1f} / {100 * s["miou_15"]:.1f}(15)' if 'miou_15' in s
            else f'{100 * s["miou"]:.1f}')
    diff, counts = render_diff(gt['semantics'], labels['semantics'], mask, scale, cs.free)
    panels = [titled(render_bev(gt['semantics'], shown, scale, class_set=cs),
                     'GT' + ('' if full else ' (camera mask)')),
              titled(render_bev(labels['semantics'], shown, scale, class_set=cs),
                     f'labels: mIoU {miou}, IoU {100 * s["geo_iou"]:.1f}'),
              titled(diff, 'difference (top voxel per column)')]
    fig = hstack(panels)
    fig = with_legend(fig, diff_legend(fig.shape[1], counts))
    return with_legend(fig, class_legend(fig.shape[1], class_set=cs))


def frame_figures(labels: dict, gt: dict | None = None, grid: VoxelGrid = OCC3D_GRID,
                  scale: int = 2, with_3d: bool = True, image_hw: tuple[int, int] = (720, 960),
                  class_set: ClassSet | None = None) -> dict:
    """All figures of one frame: ``{'bev', 'mask', '3d', 'compare'}`` (``3d`` only with
    ``with_3d``, ``compare`` only with ``gt``), in the colours of ``class_set`` (default Occ3D-nuScenes)."""
    cs = class_set or OCC3D_NUSCENES
    sem = labels['semantics']
    bev = titled(render_bev(sem, scale=scale, draw_ego=True, class_set=cs), 'labels: BEV (top voxel, shaded by height)')
    out = {'bev': with_legend(bev, class_legend(bev.shape[1], class_set=cs))}
    mask = titled(render_mask_overlay(sem, labels['mask_camera'], scale, class_set=cs),
                  'labels with mask_camera (outside dimmed)')
    mask = with_legend(mask, legend(['observed (mask_camera), outlined', 'unobserved, dimmed'],
                                    np.array([[255, 255, 255], [77, 77, 77]]), mask.shape[1], columns=1))
    out['mask'] = with_legend(mask, class_legend(mask.shape[1], class_set=cs))
    if with_3d:
        view = titled(render_voxels_3d(sem, grid, image_hw=image_hw, class_set=cs), 'labels: 3D (occupied voxels)')
        out['3d'] = with_legend(view, class_legend(view.shape[1], class_set=cs))
    if gt is not None:
        out['compare'] = comparison_figure(gt, labels, scale, class_set=cs)
    return out


def titled_panels(panels: Sequence[np.ndarray], titles: Sequence[str], caption: str | None = None,
                  legend_classes: bool = True, class_set: ClassSet | None = None) -> np.ndarray:
    """Panels side by side, each under its title, an optional caption bar on top and the class legend
    of ``class_set`` (default Occ3D-nuScenes) below (BGR ``uint8``)."""
    if len(panels) != len(titles):
        raise ValueError(f'{len(panels)} panels but {len(titles)} titles')
    fig = hstack([titled(p, t) for p, t in zip(panels, titles)])
    if caption:
        fig = titled(fig, caption)
    return with_legend(fig, class_legend(fig.shape[1], class_set=class_set)) if legend_classes else fig
