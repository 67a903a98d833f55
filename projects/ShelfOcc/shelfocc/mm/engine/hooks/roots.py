"""Where the hooks find label roots: in the dataloaders' dataset configs, so one knob moves them.

A config retargets training to other labels by overriding ``train_dataloader.dataset.data_prefix.occ``
alone; hooks that show or score "the training labels" or "the GT" read the same settings
(``data_root`` + ``data_prefix['occ']`` of the named split's dataset, as ``ShelfOccDataset``
resolves them) instead of restating them. A root given to a hook explicitly still wins; a relative
one is taken relative to the named split's ``data_root``.
"""
from __future__ import annotations

import os.path as osp
from typing import TYPE_CHECKING, Any

from shelfocc.fileio.paths import LABELS_SUBDIR

if TYPE_CHECKING:
    from mmengine.runner import Runner

SPLITS = ('train', 'val', 'test')


def dataset_config(runner: Runner, split: str) -> dict | None:
    """The dataset config of ``<split>_dataloader`` in ``runner.cfg`` (the innermost dataset of
    wrappers such as ``RepeatDataset``/``CBGSDataset``), or None when the config has none."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    cfg = getattr(runner, 'cfg', None)
    loader = _get(cfg, f'{split}_dataloader')
    ds = _get(loader, 'dataset')
    while isinstance(ds, dict) and 'data_prefix' not in ds and isinstance(ds.get('dataset'), dict):
        ds = ds['dataset']
    return ds if isinstance(ds, dict) else None


def _get(node: Any, key: str) -> Any:
    return node.get(key) if isinstance(node, dict) or hasattr(node, 'get') and hasattr(node, 'keys') else None


def split_data_root(runner: Runner, split: str) -> str:
    """``data_root`` of the split's dataset config (``''`` when unset)."""
    ds = dataset_config(runner, split) or {}
    return str(ds.get('data_root') or '')


def split_label_root(runner: Runner, split: str) -> str | None:
    """The label root the split's dataset reads: ``data_root`` joined with ``data_prefix['occ']``
    (``'gts'``, the dataset's default, when unset; absolute prefixes as they are). None when the
    config has no dataloader for ``split``."""
    ds = dataset_config(runner, split)
    if ds is None:
        return None
    occ = str((ds.get('data_prefix') or {}).get('occ', LABELS_SUBDIR))
    return occ if osp.isabs(occ) else osp.join(str(ds.get('data_root') or ''), occ)


def resolve_root(runner: Runner, root: str | None, split: str, default_split: str) -> str | None:
    """An explicit ``root`` (relative to ``split``'s ``data_root`` unless absolute), or, when
    ``root`` is None, the label root of ``default_split``'s dataset config."""
    if root is None:
        return split_label_root(runner, default_split)
    root = str(root)
    return root if osp.isabs(root) else osp.join(split_data_root(runner, split), root)


def same_root(a: str | None, b: str | None) -> bool:
    """Whether two roots name the same folder (after normalisation)."""
    return a is not None and b is not None and osp.normpath(osp.abspath(a)) == osp.normpath(osp.abspath(b))
