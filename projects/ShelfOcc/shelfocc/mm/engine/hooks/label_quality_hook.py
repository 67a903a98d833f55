"""``ShelfOccLabelQualityHook``: score the pseudo-labels against GT on the dataset's frames."""
from __future__ import annotations

import os.path as osp

from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook
from tqdm import tqdm

from shelfocc.core.metrics import format_occ3d_table, occ3d_confusion, occ3d_scores, sum_confusions
from shelfocc.fileio import load_labels, write_json


def evaluate_label_roots(infos, label_root: str, gt_root: str, max_frames=None):
    """Occ3D scores of the labels under ``label_root`` against ``gt_root`` (GT ``mask_camera``).

    Args:
        infos: iterable of frame dicts with ``scene_name`` and ``token``.
        label_root, gt_root: Occ3D layouts ``<root>/<scene>/<token>/labels.npz``.

    Returns:
        ``(scores, num_frames)``; raises :class:`~shelfocc.fileio.InputError` naming a missing file.
    """
    records = []
    infos = list(infos)[:max_frames] if max_frames else list(infos)
    for info in tqdm(infos, desc='label quality', leave=False):
        rel = osp.join(info['scene_name'], info['token'], 'labels.npz')
        gt = load_labels(osp.join(gt_root, rel))
        lab = load_labels(osp.join(label_root, rel), shape=gt['semantics'].shape)
        records.append(occ3d_confusion(gt['semantics'], lab['semantics'], gt['mask_camera']))
    return occ3d_scores(sum_confusions(records)), len(records)


@HOOKS.register_module()
class ShelfOccLabelQualityHook(Hook):
    """Before training (and before testing) evaluate ``label_root`` against ``gt_root`` once.

    Runs over the frames of the ``split`` dataloader's dataset (default the validation set, so the
    numbers compare with the model's validation scores on the same frames), logs the Occ3D table and
    writes ``<work_dir>/label_quality_<split>.json``. Roots are Occ3D layouts, relative to the
    dataset's ``data_root`` unless absolute. With either root unset the hook does nothing.

    Args:
        label_root, gt_root: the two label sets.
        split: ``'val'``, ``'test'`` or ``'train'``.
        max_frames: evaluate at most this many frames.
    """

    priority = 'LOW'

    def __init__(self, label_root=None, gt_root=None, split: str = 'val', max_frames=None):
        if split not in ('train', 'val', 'test'):
            raise ValueError(f"split must be 'train', 'val' or 'test', got {split!r}")
        self.label_root = label_root
        self.gt_root = gt_root
        self.split = split
        self.max_frames = max_frames
        self.scores = None

    def _run(self, runner) -> None:
        if self.scores is not None or not (self.label_root and self.gt_root):
            return
        dataset = getattr(runner, f'{self.split}_dataloader').dataset
        root = dataset.data_root or ''
        lab = self.label_root if osp.isabs(self.label_root) else osp.join(root, self.label_root)
        gt = self.gt_root if osp.isabs(self.gt_root) else osp.join(root, self.gt_root)
        infos = (dataset.get_data_info(i) for i in range(len(dataset)))
        self.scores, n = evaluate_label_roots(infos, lab, gt, self.max_frames)
        table = format_occ3d_table(self.scores, num_frames=n, title=f'labels {lab} vs GT {gt}')
        runner.logger.info('ShelfOccLabelQualityHook:\n' + table)
        write_json(osp.join(runner.work_dir, f'label_quality_{self.split}.json'),
                   dict(label_root=lab, gt_root=gt, num_frames=n, scores=self.scores))

    def before_train(self, runner) -> None:
        self._run(runner)

    def before_test(self, runner) -> None:
        self._run(runner)
