"""Loading of trusted local checkpoints with torch >= 2.6 under mmengine 0.10.x.

torch 2.6 changed ``torch.load``'s default to ``weights_only=True``. mmengine 0.10.7 calls
``torch.load(filename, map_location=...)`` without the argument, and its own checkpoints hold more
than tensors (the message hub with numpy scalars and ``HistoryBuffer`` objects, the config, the
optimizer state), so ``--resume`` and ``load_from`` fail with an ``UnpicklingError``.
:func:`allow_trusted_checkpoints` re-registers mmengine's local-file scheme with a loader that
passes ``weights_only=False``. Only call it for checkpoints you trust (your own work dirs):
unpickling can run arbitrary code.
"""
from __future__ import annotations

import inspect
import os.path as osp
from collections.abc import Callable
from typing import Any

import torch
from mmengine.runner.checkpoint import CheckpointLoader


def load_from_local_trusted(filename: str, map_location: str | torch.device | Callable | None = None) -> Any:
    """mmengine's ``load_from_local`` with ``weights_only=False`` (trusted files only)."""
    filename = osp.expanduser(filename)
    if not osp.isfile(filename):
        raise FileNotFoundError(f'{filename} can not be found.')
    if 'weights_only' in inspect.signature(torch.load).parameters:
        return torch.load(filename, map_location=map_location, weights_only=False)
    return torch.load(filename, map_location=map_location)


def allow_trusted_checkpoints() -> None:
    """Make mmengine load local checkpoints with ``weights_only=False`` (idempotent)."""
    CheckpointLoader.register_scheme(prefixes='', loader=load_from_local_trusted, force=True)
