"""``ShelfOccLabelQualityHook``: score the pseudo-labels against GT on the dataset's frames."""
from __future__ import annotations

import os.path as osp
from typing import TYPE_CHECKING

from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.core.metrics import format_occ3d_table
from shelfocc.fileio import write_json
from shelfocc.scoring import evaluate_label_dirs

if TYPE_CHECKING:
    from mmengine.runner import Runner


@HOOKS.register_module()
class ShelfOccLabelQualityHook(Hook):
    """Before training (and before testing) evaluate ``label_root`` against ``gt_root`` once.

    Runs over the frames of the ``split`` dataloader's dataset (default the validation set, so the
    numbers compare with the model's validation scores on the same frames), logs the Occ3D table and
    writes ``<work_dir>/label_quality_<split>.json``. Roots are Occ3D layouts, relative to the
    dataset's ``data_root`` unless absolute; they are scored by :func:`shelfocc.scoring.evaluate_label_dirs`
    (a frame without labels or GT is an :class:`~shelfocc.fileio.InputError`). With either root unset
    the hook does nothing.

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
        n = len(dataset) if not self.max_frames else min(len(dataset), self.max_frames)
        tokens = [dataset.get_data_info(i)['token'] for i in range(n)]
        res = evaluate_label_dirs(lab, gt, tokens=tokens, progress=False, json_ready=False)
        self.scores, n = res['occ3d'], res['num_frames']
        table = format_occ3d_table(self.scores, num_frames=n, title=f'labels {lab} vs GT {gt}')
        runner.logger.info('ShelfOccLabelQualityHook:\n' + table)
        write_json(osp.join(runner.work_dir, f'label_quality_{self.split}.json'),
                   dict(label_root=lab, gt_root=gt, num_frames=n, scores=self.scores))

    def before_train(self, runner: Runner) -> None:
        self._run(runner)

    def before_test(self, runner: Runner) -> None:
        self._run(runner)
