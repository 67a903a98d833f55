"""Top-down (bird's-eye) renders of Occ3D label grids.

Image orientation (all BEV renders): **x forward is up, y left is left**, i.e. grid cell
``(i, j)`` (x index ``i``, y index ``j``) lands on image row ``X - 1 - i`` and column ``Y - 1 - j``
before the integer up-scaling by ``scale`` (each cell becomes a ``scale x scale`` pixel block). The
ego (x = y = 0 for the Occ3D grid) sits in the image centre. Renders are BGR ``uint8``.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from shelfocc.core.classes import FREE, NUM_CLASSES, OCC3D_NUSCENES, ClassSet
from shelfocc.vis.palette import BACKGROUND_BGR, DIFF_BGR, OUTSIDE_BGR, class_palette_bgr


def _check_grid(name, arr, ndim=3):
    arr = np.asarray(arr)
    if arr.ndim != ndim:
        raise ValueError(f'{name} must be {ndim}-D (X, Y, Z), got shape {arr.shape}')
    return arr


def grid_to_image(cells: np.ndarray, scale: int = 1) -> np.ndarray:
    """Turn an ``(X, Y, ...)`` per-column array into image layout ``(X * s, Y * s, ...)``
    (x forward up, y left left), nearest-neighbour up-scaled by ``scale``."""
    img = np.asarray(cells)[::-1, ::-1]
    if scale != 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    return np.ascontiguousarray(img)


def top_voxels(semantics: np.ndarray, mask: ArrayLike | None = None,
               free: int = FREE, num_classes: int = NUM_CLASSES) -> tuple[np.ndarray, np.ndarray]:
    """Highest drawn voxel of every column.

    Args:
        semantics: ``(X, Y, Z)`` integer labels (``free`` and values >= ``num_classes`` are not drawn).
        mask: optional ``(X, Y, Z)`` bool-like; voxels outside it are not drawn.
        free: the free label; num_classes: labels of the class list, free included (18 for Occ3D).

    Returns:
        ``(label (X, Y) int64, z (X, Y) int64)``: label and z index of the top voxel; ``-1`` for
        both where the column is empty.
    """
    sem = _check_grid('semantics', semantics)
    occ = (sem != free) & (sem < num_classes)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != sem.shape:
            raise ValueError(f'mask shape {mask.shape} != semantics shape {sem.shape}')
        occ &= mask.astype(bool)
    nz = sem.shape[2]
    top = nz - 1 - np.argmax(occ[:, :, ::-1], axis=2)
    has = occ.any(axis=2)
    label = np.where(has, np.take_along_axis(sem, top[:, :, None], axis=2)[:, :, 0], -1).astype(np.int64)
    return label, np.where(has, top, -1).astype(np.int64)


def height_shade(z: np.ndarray, num_z: int, low: float = 0.45) -> np.ndarray:
    """Brightness factor of a voxel at z index ``z``: ``low`` at the bottom layer, 1 at the top."""
    return low + (1.0 - low) * np.asarray(z, dtype=np.float64) / max(num_z - 1, 1)


def render_bev(semantics: np.ndarray, mask: ArrayLike | None = None, scale: int = 2, shade: bool = True,
               draw_ego: bool = False, class_set: ClassSet | None = None) -> np.ndarray:
    """BEV render: the top voxel of every column in its class colour, shaded by height.

    Args:
        semantics: ``(X, Y, Z)`` labels of ``class_set`` (Occ3D-nuScenes: 0..17).
        mask: optional ``(X, Y, Z)``: draw only voxels inside it (e.g. the evaluation mask).
        scale: pixels per grid cell.
        shade: darken lower voxels (:func:`height_shade`); False draws the plain palette colour.
        draw_ego: mark the grid centre (the ego for the Occ3D grid) with a white triangle
            pointing forward.
        class_set: the labels' class list (default Occ3D-nuScenes): its free label is not drawn, and
            colours are its palette's by label id (:func:`~shelfocc.vis.palette.class_palette_bgr`).

    Returns:
        ``(X * scale, Y * scale, 3) uint8`` BGR.
    """
    class_set = class_set or OCC3D_NUSCENES
    label, z = top_voxels(semantics, mask, class_set.free, class_set.num_classes)
    colour = class_palette_bgr(class_set)[np.clip(label, 0, class_set.num_classes - 1)].astype(np.float64)
    if shade:
        colour *= height_shade(np.maximum(z, 0), np.shape(semantics)[2])[..., None]
    colour[label < 0] = BACKGROUND_BGR
    img = grid_to_image(np.round(colour).astype(np.uint8), scale)
    if draw_ego:
        _draw_ego(img, scale)
    return img


def _draw_ego(img: np.ndarray, scale: int) -> None:
    import cv2
    h, w = img.shape[:2]
    cy, cx, s = h / 2.0, w / 2.0, max(2.0 * scale, 4.0)
    pts = np.array([[cx, cy - 1.5 * s], [cx - s, cy + s], [cx + s, cy + s]], dtype=np.int32)
    cv2.fillConvexPoly(img, pts, (255, 255, 255), lineType=cv2.LINE_AA)


def diff_categories(gt: np.ndarray, pred: np.ndarray, mask: ArrayLike | None = None,
                    free: int = FREE) -> np.ndarray:
    """Per-voxel comparison category inside ``mask``.

    Returns:
        ``(X, Y, Z) int8``: 0 correct (same non-free class), 1 wrong class (both occupied), 2 false
        occupied (GT free, prediction occupied), 3 missed (GT occupied, prediction free), -1 both
        free or outside the mask.
    """
    gt = _check_grid('gt', gt)
    pred = _check_grid('pred', pred)
    if gt.shape != pred.shape:
        raise ValueError(f'gt shape {gt.shape} != pred shape {pred.shape}')
    g_occ, p_occ = gt != free, pred != free
    cat = np.full(gt.shape, -1, dtype=np.int8)
    cat[g_occ & p_occ & (gt == pred)] = 0
    cat[g_occ & p_occ & (gt != pred)] = 1
    cat[~g_occ & p_occ] = 2
    cat[g_occ & ~p_occ] = 3
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != gt.shape:
            raise ValueError(f'mask shape {mask.shape} != gt shape {gt.shape}')
        cat[~mask.astype(bool)] = -1
    return cat


def render_diff(gt: np.ndarray, pred: np.ndarray, mask: ArrayLike | None = None,
                scale: int = 2, free: int = FREE) -> tuple[np.ndarray, np.ndarray]:
    """BEV difference map of a label grid against GT, inside ``mask`` (GT ``mask_camera``); ``free`` is
    the class list's free label.

    Every column shows the category (:func:`diff_categories`) of its **highest** voxel that is
    occupied in GT or prediction inside the mask: green correct, amber wrong class, red false
    occupied, blue missed (:data:`~shelfocc.vis.palette.DIFF_BGR`). Columns whose masked voxels are
    all free in both are dark grey, columns without any mask voxel black.

    Returns:
        ``(image (X * scale, Y * scale, 3) uint8 BGR, counts (4,) int64)``: the voxel count of each
        category over the whole masked grid.
    """
    cat = diff_categories(gt, pred, mask, free)
    shown = cat >= 0
    nz = cat.shape[2]
    top = nz - 1 - np.argmax(shown[:, :, ::-1], axis=2)
    has = shown.any(axis=2)
    col_cat = np.where(has, np.take_along_axis(cat, top[:, :, None], axis=2)[:, :, 0], -1)
    colour = np.empty(cat.shape[:2] + (3,), dtype=np.uint8)
    colour[:] = BACKGROUND_BGR
    colour[has] = DIFF_BGR[col_cat[has]]
    if mask is not None:
        in_mask = np.asarray(mask).astype(bool).any(axis=2)
        colour[~in_mask] = OUTSIDE_BGR
    counts = np.bincount(cat[shown].astype(np.int64), minlength=4)[:4].astype(np.int64)
    return grid_to_image(colour, scale), counts


def render_mask_overlay(semantics: np.ndarray, mask: np.ndarray, scale: int = 2,
                        dim: float = 0.3, class_set: ClassSet | None = None) -> np.ndarray:
    """BEV of the labels (of ``class_set``, default Occ3D-nuScenes) with the camera mask laid over it.

    Columns that hold no mask voxel are dimmed to ``dim`` of their brightness, and the outer outline
    of the masked area (after closing one-cell gaps) is drawn in white.

    Returns:
        ``(X * scale, Y * scale, 3) uint8`` BGR.
    """
    import cv2
    img = render_bev(semantics, scale=scale, class_set=class_set).astype(np.float64)
    mask = np.asarray(mask)
    if mask.shape != np.shape(semantics):
        raise ValueError(f'mask shape {mask.shape} != semantics shape {np.shape(semantics)}')
    cols = grid_to_image(mask.astype(bool).any(axis=2), scale)
    img[~cols] *= dim
    img = np.round(img).astype(np.uint8)
    closed = cv2.morphologyEx(cols.astype(np.uint8), cv2.MORPH_CLOSE,
                              np.ones((2 * scale + 1, 2 * scale + 1), np.uint8))
    contours, _ = cv2.findContours(closed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(img, contours, -1, (255, 255, 255), 1)
    return img
