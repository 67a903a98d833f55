"""``LoadShelfOccDepth``: foundation-model depth caches as per-feature-cell depth targets."""
from __future__ import annotations

import os.path as osp

import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS

from shelfocc.fileio import load_depth
from shelfocc.fileio.paths import DEPTH_EXT, cache_path


@TRANSFORMS.register_module()
class LoadShelfOccDepth(BaseTransform):
    """Depth targets for the lift's depth distribution (BEVDepth-style auxiliary supervision).

    Reads the depth cache of every view (``<depth_root>/<img_rel_path stem>.npz``, z-depth in
    metres, 0 = invalid, at any resolution; the same caches the label engine fuses), maps each
    depth pixel centre into the augmented image (``img_aug_matrix``), and keeps per feature cell
    (``downsample`` pixels) the smallest valid depth, as BEVDepth does with LiDAR points.

    Put it after ``ShelfOccImageAug``.

    Required Keys:

    - images (dict): per camera ``img_rel_path`` (set by ``ShelfOccDataset``) and the original
      image ``height``, ``width``
    - data_root (str), for a relative ``depth_root``
    - img_aug_matrix (list of C ``(3, 3)``), img_shape ``(H, W)``

    Added Keys:

    - gt_depth (np.float32, ``(C, H // downsample, W // downsample)``): 0 where no target

    Args:
        depth_root: cache root (relative paths are joined to ``data_root`` in the results).
        downsample: feature stride of the lifted feature map.
        max_depth: drop targets farther than this (metres; bogus sky depths).
    """

    def __init__(self, depth_root: str, downsample: int = 16, max_depth: float = 60.0):
        self.depth_root = depth_root
        self.downsample = downsample
        self.max_depth = max_depth

    def _path(self, results, rel):
        root = self.depth_root
        if not osp.isabs(root):
            root = osp.join(results.get('data_root') or '', root)
        return cache_path(root, rel, DEPTH_EXT)

    def transform(self, results: dict) -> dict:
        h_out, w_out = results['img_shape'][:2]
        fh, fw = h_out // self.downsample, w_out // self.downsample
        targets = []
        for (cam, info), m in zip(results['images'].items(), results['img_aug_matrix']):
            path = self._path(results, info['img_rel_path'])
            depth, _ = load_depth(path, where=f'sample {results.get("token", "?")!r} {cam}')
            hd, wd = depth.shape
            h0 = int(info.get('height', hd))
            w0 = int(info.get('width', wd))
            rows, cols = np.nonzero((depth > 0) & (depth < self.max_depth) & np.isfinite(depth))
            d = depth[rows, cols]
            # depth pixel centre -> original image pixel coordinates -> augmented image
            u = (cols + 0.5) * (w0 / wd)
            v = (rows + 0.5) * (h0 / hd)
            uv = m[:2, :2] @ np.stack([u, v]) + m[:2, 2:3]
            cu = np.floor(uv[0] / self.downsample).astype(np.int64)
            cv = np.floor(uv[1] / self.downsample).astype(np.int64)
            ok = (cu >= 0) & (cu < fw) & (cv >= 0) & (cv < fh)
            flat = cv[ok] * fw + cu[ok]
            out = np.full(fh * fw, np.inf, dtype=np.float32)
            np.minimum.at(out, flat, d[ok].astype(np.float32))
            out[~np.isfinite(out)] = 0.0
            targets.append(out.reshape(fh, fw))
        results['gt_depth'] = np.stack(targets)
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(depth_root={self.depth_root!r}, '
                f'downsample={self.downsample}, max_depth={self.max_depth})')
