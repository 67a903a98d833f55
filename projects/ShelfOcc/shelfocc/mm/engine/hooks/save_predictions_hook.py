"""``ShelfOccSavePredictionsHook``: write test predictions in the Occ3D layout."""
from __future__ import annotations

import os.path as osp
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.fileio import save_labels
from shelfocc.fileio.paths import label_path

if TYPE_CHECKING:
    from mmengine.runner import Runner


@HOOKS.register_module()
class ShelfOccSavePredictionsHook(Hook):
    """Save every test prediction as ``<out_dir>/<scene_name>/<token>/labels.npz``.

    ``semantics`` is the predicted ``(X, Y, Z) uint8`` grid; predictions carry no masks, so
    ``mask_camera`` and ``mask_lidar`` are written as all ones (evaluation uses the GT masks).
    ``tools/eval_labels.py --pred-root <out_dir> --gt-root <gts>`` scores them offline.

    Args:
        out_dir: output root (relative paths are under the work dir).
    """

    priority = 'LOW'

    def __init__(self, out_dir: str = 'predictions'):
        self.out_dir = out_dir

    def after_test_iter(self, runner: Runner, batch_idx: int, data_batch: dict | tuple | list | None = None,
                        outputs: Sequence | None = None) -> None:
        root = self.out_dir if osp.isabs(self.out_dir) else osp.join(runner.work_dir, self.out_dir)
        for ds in outputs or []:
            sem = ds.pred_occ.semantics.cpu().numpy().astype(np.uint8)
            ones = np.ones_like(sem)
            meta = ds.metainfo
            save_labels(label_path(root, meta['scene_name'], meta['token']), sem, ones, ones)
