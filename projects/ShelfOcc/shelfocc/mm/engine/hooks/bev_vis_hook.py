"""``ShelfOccBEVVisHook``: BEV images of prediction, label and GT for a few validation samples."""
from __future__ import annotations

import os
import os.path as osp

import cv2
import numpy as np
from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.core.classes import FREE
from shelfocc.fileio import InputError, load_labels, write_bytes

#: Occ3D colours (RGB) of classes 0..16; free is drawn black.
PALETTE = np.array([
    [0, 0, 0], [255, 120, 50], [255, 192, 203], [255, 255, 0], [0, 150, 245], [0, 255, 255],
    [200, 180, 0], [255, 0, 0], [255, 240, 150], [135, 60, 0], [160, 32, 240], [255, 0, 255],
    [139, 137, 137], [75, 0, 75], [150, 240, 80], [230, 230, 250], [0, 175, 0]], dtype=np.uint8)


def bev_image(semantics: np.ndarray, mask=None, scale: int = 2) -> np.ndarray:
    """Top-down render ``(X * scale, Y * scale, 3) uint8`` RGB of ``(X, Y, Z)`` labels.

    Each column shows its highest non-free voxel, darker the lower it is; ego x (forward) points up
    in the image and ego y (left) points left. ``mask`` (``(X, Y, Z)`` bool, optional) greys out
    columns with no masked voxel.
    """
    sem = np.asarray(semantics)
    nz = sem.shape[2]
    occ = sem != FREE
    top = nz - 1 - np.argmax(occ[:, :, ::-1], axis=2)                  # (X, Y) highest occupied
    has = occ.any(axis=2)
    cls = np.take_along_axis(sem, top[..., None], axis=2)[..., 0].clip(0, len(PALETTE) - 1)
    shade = 0.45 + 0.55 * (top + 1) / nz
    img = (PALETTE[cls].astype(np.float32) * shade[..., None]).astype(np.uint8)
    img[~has] = 0
    if mask is not None:
        img[~np.asarray(mask, dtype=bool).any(axis=2)] = 60
    img = img[::-1, ::-1].copy()                                          # x up, y left
    return cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


@HOOKS.register_module()
class ShelfOccBEVVisHook(Hook):
    """Render ``prediction | label | GT`` BEV panels of the first ``num_samples`` evaluated samples.

    PNGs go to ``<work_dir>/<out_dir>/<val|test>_<epoch or iter>/<token>.png`` and, through
    ``runner.visualizer.add_image``, to the configured visualizer backends (Local, TensorBoard,
    WandB). The label panel is read from ``label_root`` (an Occ3D layout
    ``<label_root>/<scene>/<token>/labels.npz``, relative to the dataset's ``data_root`` unless
    absolute) when set, e.g. the pseudo-labels the model was trained on.

    Args:
        num_samples: samples per evaluation.
        label_root: optional training-label root.
        out_dir: folder under the work dir.
        scale: pixels per voxel.
    """

    priority = 'LOW'

    def __init__(self, num_samples: int = 4, label_root=None, out_dir: str = 'bev_vis', scale: int = 2):
        self.num_samples = num_samples
        self.label_root = label_root
        self.out_dir = out_dir
        self.scale = scale
        self._count = 0

    def before_val_epoch(self, runner) -> None:
        self._count = 0

    def before_test_epoch(self, runner) -> None:
        self._count = 0

    def _label_path(self, runner, meta: dict, mode: str):
        if not self.label_root:
            return None
        root = self.label_root
        if not osp.isabs(root):
            loader = runner.val_dataloader if mode == 'val' else runner.test_dataloader
            root = osp.join(loader.dataset.data_root or '', root)
        return osp.join(root, meta['scene_name'], meta['token'], 'labels.npz')

    def _render(self, runner, outputs, mode: str) -> None:
        for ds in outputs:
            if self._count >= self.num_samples:
                return
            self._count += 1
            meta = ds.metainfo
            pred = ds.pred_occ.semantics.cpu().numpy()
            ann = ds.eval_ann_info or {}
            panels = [bev_image(pred, scale=self.scale)]
            path = self._label_path(runner, meta, mode)
            if path is not None:
                try:
                    panels.append(bev_image(load_labels(path, shape=pred.shape)['semantics'],
                                            scale=self.scale))
                except InputError as e:
                    runner.logger.warning(f'ShelfOccBEVVisHook: {e}')
            if 'voxel_semantics' in ann:
                panels.append(bev_image(ann['voxel_semantics'], mask=ann.get('mask_eval'),
                                        scale=self.scale))
            sep = np.full((panels[0].shape[0], 4, 3), 255, np.uint8)
            img = np.concatenate(sum([[p, sep] for p in panels], [])[:-1], axis=1)
            step = runner.epoch if mode == 'val' else runner.iter
            name = f'{mode}_{meta.get("token", self._count)}'
            folder = osp.join(runner.work_dir, self.out_dir, f'{mode}_{step}')
            os.makedirs(folder, exist_ok=True)
            ok, buf = cv2.imencode('.png', img[..., ::-1])
            if ok:
                write_bytes(osp.join(folder, f'{meta.get("token", self._count)}.png'), buf.tobytes())
            runner.visualizer.add_image(name, img, step=step)

    def after_val_iter(self, runner, batch_idx, data_batch=None, outputs=None) -> None:
        self._render(runner, outputs or [], 'val')

    def after_test_iter(self, runner, batch_idx, data_batch=None, outputs=None) -> None:
        self._render(runner, outputs or [], 'test')
