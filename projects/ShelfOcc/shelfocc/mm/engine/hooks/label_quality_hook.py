"""``ShelfOccLabelQualityHook``: score the pseudo-labels against GT on the dataset's frames."""
from __future__ import annotations

import os.path as osp
from typing import TYPE_CHECKING

from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook

from shelfocc.core.classes import OCC3D_NUSCENES, ClassSet
from shelfocc.core.metrics import format_occ3d_table
from shelfocc.fileio import write_json
from shelfocc.mm.engine.hooks.roots import resolve_root, same_root
from shelfocc.scoring import evaluate_label_dirs

if TYPE_CHECKING:
    from mmengine.runner import Runner


@HOOKS.register_module()
class ShelfOccLabelQualityHook(Hook):
    """Before training (and before testing) score the training labels against the GT once.

    Runs over the frames of the ``split`` dataloader's dataset (default the validation set, so the
    numbers compare with the model's validation scores on the same frames), logs the Occ3D table and
    writes ``<work_dir>/label_quality_<split>.json`` (strict JSON: undefined scores are ``null``).

    By default both roots come from the config, so retargeting a config by overriding
    ``train_dataloader.dataset.data_prefix.occ`` alone moves the hook too: the labels are those the
    training dataloader's dataset reads, the GT those the ``split`` dataloader's dataset reads
    (``data_root`` + ``data_prefix['occ']`` of each). When the two are the same folder (a model
    trained on the GT itself) there is nothing to score and the hook logs that. Explicit roots are
    Occ3D layouts, relative to the ``split`` dataset's ``data_root`` unless absolute. Scoring is
    :func:`shelfocc.scoring.evaluate_label_dirs` with the ``split`` dataset's class list (``class_set`` of a
    ``ShelfOccDataset``; a frame without labels or GT is an :class:`~shelfocc.fileio.InputError`).

    Args:
        label_root: the labels to score (default: the training dataset's label root).
        gt_root: the reference (default: the ``split`` dataset's label root).
        split: ``'val'``, ``'test'`` or ``'train'``.
        max_frames: evaluate at most this many frames.
    """

    priority = 'LOW'

    def __init__(self, label_root: str | None = None, gt_root: str | None = None, split: str = 'val',
                 max_frames: int | None = None):
        if split not in ('train', 'val', 'test'):
            raise ValueError(f"split must be 'train', 'val' or 'test', got {split!r}")
        self.label_root = label_root
        self.gt_root = gt_root
        self.split = split
        self.max_frames = max_frames
        self.scores = None
        self._done = False

    def roots(self, runner: Runner) -> tuple[str | None, str | None]:
        """``(labels, GT)``: the resolved roots (None where the config has no such dataloader)."""
        return (resolve_root(runner, self.label_root, self.split, 'train'),
                resolve_root(runner, self.gt_root, self.split, self.split))

    def _run(self, runner) -> None:
        if self._done:
            return
        self._done = True
        lab, gt = self.roots(runner)
        if lab is None or gt is None:
            runner.logger.info('ShelfOccLabelQualityHook: no training or GT label root in the config; '
                               'nothing to score')
            return
        if same_root(lab, gt):
            runner.logger.info(f'ShelfOccLabelQualityHook: the training labels are the GT ({gt}); '
                               'nothing to score')
            return
        lab, gt = osp.normpath(osp.abspath(lab)), osp.normpath(osp.abspath(gt))
        dataset = getattr(runner, f'{self.split}_dataloader').dataset
        n = len(dataset) if not self.max_frames else min(len(dataset), self.max_frames)
        tokens = [dataset.get_data_info(i)['token'] for i in range(n)]
        classes = getattr(dataset, 'class_set', None)  # ShelfOccDataset's class_list; other datasets: the default
        classes = classes if isinstance(classes, ClassSet) else OCC3D_NUSCENES
        res = evaluate_label_dirs(lab, gt, tokens=tokens, progress=False, json_ready=False, class_set=classes)
        self.scores, n = res['occ3d'], res['num_frames']
        table = format_occ3d_table(self.scores, num_frames=n, title=f'labels {lab} vs GT {gt}')
        runner.logger.info('ShelfOccLabelQualityHook:\n' + table)
        write_json(osp.join(runner.work_dir, f'label_quality_{self.split}.json'),
                   dict(label_root=lab, gt_root=gt, num_frames=n, scores=self.scores))

    def before_train(self, runner: Runner) -> None:
        self._run(runner)

    def before_test(self, runner: Runner) -> None:
        self._run(runner)
