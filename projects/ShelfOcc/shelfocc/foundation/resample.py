"""Resampling model outputs back to the cache resolution (nearest, so depth edges do not smear)."""
from __future__ import annotations

import numpy as np


def resize_nearest(arr: np.ndarray, out_hw: tuple) -> np.ndarray:
    """Nearest resize of ``(h, w)`` to ``out_hw`` with pixel-centre alignment.

    Output pixel ``(r, c)`` takes source pixel ``floor((r + 0.5) * h / H)``, ``floor((c + 0.5) * w / W)``.
    """
    h, w = arr.shape[:2]
    oh, ow = out_hw
    rows = np.minimum(((np.arange(oh) + 0.5) * h / oh).astype(np.int64), h - 1)
    cols = np.minimum(((np.arange(ow) + 0.5) * w / ow).astype(np.int64), w - 1)
    return arr[rows[:, None], cols[None, :]]


def model_to_map(values: np.ndarray, k_image: np.ndarray, k_model: np.ndarray, image_hw: tuple,
                 out_hw: tuple, fill: float = 0.0) -> np.ndarray:
    """Sample a model-resolution map back onto the cache grid, undoing the model's resize and crop.

    The model saw the image through ``u_model = a_u * u + b_u`` (likewise v), recovered from the
    image intrinsics ``k_image`` (at ``image_hw``) and the model's own ``k_model``:
    ``a_u = fx_model / fx``, ``b_u = cx_model - a_u * cx``. Cache pixel ``(r, c)`` of ``out_hw`` has its
    centre at image coordinates ``u = (c + 0.5) * W / w``; it takes the model pixel containing
    ``(a_u u + b_u, a_v v + b_v)``, or ``fill`` when that falls outside the model image (cropped).
    z-depth is unchanged by resizing and cropping, so values are copied as they are.

    Args:
        values: ``(h_m, w_m)`` model output.
        k_image, k_model: ``(3, 3)`` intrinsics.
        image_hw, out_hw: ``(H, W)`` of the image and ``(h, w)`` of the cache map.
    """
    hm, wm = values.shape[:2]
    big_h, big_w = image_hw
    oh, ow = out_hw
    au, av = k_model[0, 0] / k_image[0, 0], k_model[1, 1] / k_image[1, 1]
    bu, bv = k_model[0, 2] - au * k_image[0, 2], k_model[1, 2] - av * k_image[1, 2]
    u = (np.arange(ow) + 0.5) * big_w / ow
    v = (np.arange(oh) + 0.5) * big_h / oh
    cols = np.floor(au * u + bu).astype(np.int64)
    rows = np.floor(av * v + bv).astype(np.int64)
    ok = (rows[:, None] >= 0) & (rows[:, None] < hm) & (cols[None] >= 0) & (cols[None] < wm)
    out = values[rows.clip(0, hm - 1)[:, None], cols.clip(0, wm - 1)[None, :]]
    return np.where(ok, out, fill).astype(values.dtype)
