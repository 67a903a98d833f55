"""``ShelfOccBEVVisHook``: BEV images of prediction, label and GT for a few validation samples."""
from __future__ import annotations

import os.path as osp
from collections.abc import Sequence
from typing import TYPE_CHECKING

from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.core.classes import CLASS_SETS, OCC3D_NUSCENES, ClassSet
from shelfocc.fileio import InputError, load_labels
from shelfocc.fileio.paths import label_path
from shelfocc.mm.engine.hooks.roots import resolve_root, same_root, split_label_root
from shelfocc.vis import render_bev, save_png
from shelfocc.vis.figures import titled_panels

if TYPE_CHECKING:
    from mmengine.runner import Runner


def class_set_of(metainfo: dict, dataset: object = None) -> ClassSet:
    """The class list of the evaluated samples: the dataset's (``ShelfOccDataset.class_set``), else the
    preset whose label count and free id a sample's metainfo gives (``num_classes``, ``free_index``),
    else an anonymous list of that size (its palette is then derived from the ids); Occ3D-nuScenes
    when the metainfo gives neither."""
    own = getattr(dataset, 'class_set', None)
    if isinstance(own, ClassSet):
        return own
    n, free = metainfo.get('num_classes'), metainfo.get('free_index')
    if n is None and free is None:
        return OCC3D_NUSCENES
    n = int(n) if n is not None else OCC3D_NUSCENES.num_classes
    free = int(free) if free is not None else n - 1
    for preset in CLASS_SETS.values():
        if (preset.num_classes, preset.free) == (n, free):
            return preset
    return ClassSet('custom', tuple(f'class_{i}' if i != free else 'free' for i in range(n)), free)


def _dataset(runner: Runner, mode: str) -> object:
    try:
        return getattr(runner, f'{mode}_dataloader').dataset
    except (AttributeError, RuntimeError):     # a runner without that dataloader
        return None


@HOOKS.register_module()
class ShelfOccBEVVisHook(Hook):
    """Render ``prediction | training labels | GT`` BEV panels of the first ``num_samples`` evaluated samples.

    Panels are :func:`shelfocc.vis.render_bev` renders (x forward up, y left left, shaded by height;
    the GT panel shows only the voxels of its evaluation mask), side by side, each titled, with a
    class legend below, in the palette of the dataset's class list (:func:`class_set_of`). PNGs go to
    ``<work_dir>/<out_dir>/<val|test>_<epoch or iter>/<frame_idx>_<token>.png`` and, through
    ``runner.visualizer.add_image`` (as RGB), to the configured visualizer backends (Local,
    TensorBoard, WandB).

    The label panel shows the labels the model is trained on: by default those the training
    dataloader's dataset reads (its ``data_root`` + ``data_prefix['occ']`` in the config), so a config
    that retargets training by overriding ``data_prefix.occ`` moves the panel with it. The panel is
    left out when that root is the evaluated GT root itself, or when the config has no training
    dataloader.

    Args:
        num_samples: samples per evaluation.
        label_root: None (default): the training dataset's label root; a path: that Occ3D layout
            ``<label_root>/<scene>/<token>/labels.npz`` (relative to the evaluated dataset's
            ``data_root`` unless absolute); False: no label panel.
        out_dir: folder under the work dir.
        scale: pixels per voxel.
    """

    priority = 'LOW'

    def __init__(self, num_samples: int = 4, label_root: str | bool | None = None, out_dir: str = 'bev_vis',
                 scale: int = 2):
        self.num_samples = num_samples
        self.label_root = label_root
        self.out_dir = out_dir
        self.scale = scale
        self._count = 0

    def before_val_epoch(self, runner: Runner) -> None:
        self._count = 0

    def before_test_epoch(self, runner: Runner) -> None:
        self._count = 0

    def label_root_for(self, runner: Runner, mode: str) -> str | None:
        """The resolved label-panel root for ``mode`` (``'val'``/``'test'``), or None for none."""
        if self.label_root is False or self.label_root == '':
            return None
        root = resolve_root(runner, self.label_root, mode, 'train')
        if self.label_root is None and same_root(root, split_label_root(runner, mode)):
            return None                           # trained on the GT it is evaluated on
        return root

    def _render(self, runner: Runner, outputs: Sequence, mode: str) -> None:
        for ds in outputs:
            if self._count >= self.num_samples:
                return
            self._count += 1
            meta = ds.metainfo
            pred = ds.pred_occ.semantics.cpu().numpy()
            ann = ds.eval_ann_info or {}
            cs = class_set_of(meta, _dataset(runner, mode))
            panels = [render_bev(pred, scale=self.scale, class_set=cs)]
            titles = ['prediction']
            root = self.label_root_for(runner, mode)
            if root is not None:
                path = label_path(root, meta['scene_name'], meta['token'])
                try:
                    panels.append(render_bev(load_labels(path, pred.shape, cs.num_classes)['semantics'],
                                             scale=self.scale, class_set=cs))
                    titles.append('training labels' if self.label_root is None else 'labels')
                except InputError as e:
                    runner.logger.warning(f'ShelfOccBEVVisHook: {e}')
            if 'voxel_semantics' in ann:
                panels.append(render_bev(ann['voxel_semantics'], mask=ann.get('mask_eval'),
                                         scale=self.scale, class_set=cs))
                titles.append('GT (eval mask)')
            token = meta.get('token', self._count)
            frame = meta.get('frame_idx')
            stem = f'{int(frame):03d}_{token}' if frame is not None else str(token)
            caption = f'{meta.get("scene_name", "")} frame {frame} {token}'.strip() if frame is not None \
                else f'{meta.get("scene_name", "")} {token}'.strip()
            img = titled_panels(panels, titles, caption=caption, class_set=cs)      # BGR
            step = runner.epoch if mode == 'val' else runner.iter
            folder = osp.join(runner.work_dir, self.out_dir, f'{mode}_{step}')
            save_png(osp.join(folder, f'{stem}.png'), img)
            runner.visualizer.add_image(f'{mode}_{stem}', img[..., ::-1].copy(), step=step)  # RGB

    def after_val_iter(self, runner: Runner, batch_idx: int, data_batch: dict | tuple | list | None = None,
                       outputs: Sequence | None = None) -> None:
        self._render(runner, outputs or [], 'val')

    def after_test_iter(self, runner: Runner, batch_idx: int, data_batch: dict | tuple | list | None = None,
                        outputs: Sequence | None = None) -> None:
        self._render(runner, outputs or [], 'test')
