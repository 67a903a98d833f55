"""``ShelfOccImageAug``: resize and crop every view to the network input, keeping intrinsics exact."""
from __future__ import annotations

import cv2
import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS


@TRANSFORMS.register_module()
class ShelfOccImageAug(BaseTransform):
    """BEVDet-style resize + crop of all views to ``final_dim``, with the intrinsics updated.

    The scale is ``max(H_out / H, W_out / W)`` times a factor drawn from ``resize_lim`` (training)
    or 1 (``test_mode``); the crop keeps ``bot_pct_lim`` of the bottom cut away (random in training,
    the mean in test) and centres horizontally (random in training). No flips or rotations, so the
    voxel labels need no change.

    Required Keys:

    - img (list of C ``(H, W, 3)`` arrays), cam2img (list of C ``(3, 3)`` or ``(4, 4)``)

    Modified Keys:

    - img (list of C ``(H_out, W_out, 3)``), cam2img (list of C ``(3, 3) float64``), img_shape,
      pad_shape (``(H_out, W_out)``)

    Added Keys:

    - img_aug_matrix (list of C ``(3, 3) float64``): original to augmented pixel coordinates

    Args:
        final_dim: ``(H_out, W_out)``.
        resize_lim: ``(lo, hi)`` extra scale factors in training.
        bot_pct_lim: ``(lo, hi)`` fraction of the resized height cropped from the bottom.
        test_mode: deterministic (mean crop, no extra scale).
    """

    def __init__(self, final_dim, resize_lim=(1.0, 1.0), bot_pct_lim=(0.0, 0.0), test_mode=False):
        self.final_dim = (int(final_dim[0]), int(final_dim[1]))
        self.resize_lim = tuple(resize_lim)
        self.bot_pct_lim = tuple(bot_pct_lim)
        self.test_mode = test_mode

    def _params(self, h: int, w: int):
        fh, fw = self.final_dim
        scale = max(fh / h, fw / w)
        if not self.test_mode:
            scale *= np.random.uniform(*self.resize_lim)
        nh, nw = int(round(h * scale)), int(round(w * scale))
        nh, nw = max(nh, fh), max(nw, fw)
        bot = np.mean(self.bot_pct_lim) if self.test_mode else np.random.uniform(*self.bot_pct_lim)
        y0 = int(np.clip((1.0 - bot) * nh - fh, 0, nh - fh))
        x0 = (nw - fw) // 2 if self.test_mode else int(np.random.randint(0, nw - fw + 1))
        return nh, nw, x0, y0

    def transform(self, results: dict) -> dict:
        fh, fw = self.final_dim
        imgs, ks, mats = [], [], []
        for img, k in zip(results['img'], results['cam2img']):
            h, w = img.shape[:2]
            nh, nw, x0, y0 = self._params(h, w)
            out = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)[y0:y0 + fh, x0:x0 + fw]
            # continuous pixel coordinates (pixel c covers [c, c + 1)): resizing maps u -> u * nw / w
            # (cv2 aligns pixel edges), cropping maps u -> u - x0; new intrinsics = m @ cam2img
            m = np.array([[nw / w, 0.0, -x0], [0.0, nh / h, -y0], [0.0, 0.0, 1.0]])
            imgs.append(np.ascontiguousarray(out))
            ks.append(m @ np.asarray(k, dtype=np.float64)[:3, :3])
            mats.append(m)
        results['img'] = imgs
        results['cam2img'] = ks
        results['img_aug_matrix'] = mats
        results['img_shape'] = (fh, fw)
        results['pad_shape'] = (fh, fw)
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(final_dim={self.final_dim}, resize_lim={self.resize_lim}, '
                f'bot_pct_lim={self.bot_pct_lim}, test_mode={self.test_mode})')
