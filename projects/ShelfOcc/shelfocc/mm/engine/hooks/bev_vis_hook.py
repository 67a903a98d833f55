"""``ShelfOccBEVVisHook``: BEV images of prediction, label and GT for a few validation samples."""
from __future__ import annotations

import os.path as osp
from collections.abc import Sequence
from typing import TYPE_CHECKING

from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.fileio import InputError, load_labels
from shelfocc.fileio.paths import label_path
from shelfocc.vis import hstack, render_bev, save_png

if TYPE_CHECKING:
    from mmengine.runner import Runner


@HOOKS.register_module()
class ShelfOccBEVVisHook(Hook):
    """Render ``prediction | label | GT`` BEV panels of the first ``num_samples`` evaluated samples.

    Panels are :func:`shelfocc.vis.render_bev` renders (x forward up, y left left, shaded by height;
    the GT panel shows only the voxels of its evaluation mask), side by side. PNGs go to
    ``<work_dir>/<out_dir>/<val|test>_<epoch or iter>/<token>.png`` and, through
    ``runner.visualizer.add_image`` (as RGB), to the configured visualizer backends (Local,
    TensorBoard, WandB). The label panel is read from ``label_root`` (an Occ3D layout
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

    def before_val_epoch(self, runner: Runner) -> None:
        self._count = 0

    def before_test_epoch(self, runner: Runner) -> None:
        self._count = 0

    def _label_path(self, runner, meta: dict, mode: str):
        if not self.label_root:
            return None
        root = self.label_root
        if not osp.isabs(root):
            loader = runner.val_dataloader if mode == 'val' else runner.test_dataloader
            root = osp.join(loader.dataset.data_root or '', root)
        return label_path(root, meta['scene_name'], meta['token'])

    def _render(self, runner, outputs, mode: str) -> None:
        for ds in outputs:
            if self._count >= self.num_samples:
                return
            self._count += 1
            meta = ds.metainfo
            pred = ds.pred_occ.semantics.cpu().numpy()
            ann = ds.eval_ann_info or {}
            panels = [render_bev(pred, scale=self.scale)]
            path = self._label_path(runner, meta, mode)
            if path is not None:
                try:
                    panels.append(render_bev(load_labels(path, shape=pred.shape)['semantics'],
                                             scale=self.scale))
                except InputError as e:
                    runner.logger.warning(f'ShelfOccBEVVisHook: {e}')
            if 'voxel_semantics' in ann:
                panels.append(render_bev(ann['voxel_semantics'], mask=ann.get('mask_eval'),
                                         scale=self.scale))
            img = hstack(panels)                                           # BGR
            step = runner.epoch if mode == 'val' else runner.iter
            name = f'{mode}_{meta.get("token", self._count)}'
            folder = osp.join(runner.work_dir, self.out_dir, f'{mode}_{step}')
            save_png(osp.join(folder, f'{meta.get("token", self._count)}.png'), img)
            runner.visualizer.add_image(name, img[..., ::-1].copy(), step=step)  # visualizers take RGB

    def after_val_iter(self, runner: Runner, batch_idx: int, data_batch: dict | tuple | list | None = None,
                       outputs: Sequence | None = None) -> None:
        self._render(runner, outputs or [], 'val')

    def after_test_iter(self, runner: Runner, batch_idx: int, data_batch: dict | tuple | list | None = None,
                        outputs: Sequence | None = None) -> None:
        self._render(runner, outputs or [], 'test')
