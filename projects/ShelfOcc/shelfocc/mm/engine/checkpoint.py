"""Loading of trusted local checkpoints with torch >= 2.6 under mmengine 0.10.x.

torch 2.6 changed ``torch.load``'s default to ``weights_only=True``. mmengine 0.10.7 calls
``torch.load(filename, map_location=...)`` without the argument, and its own checkpoints hold more
than tensors (the message hub with numpy scalars and ``HistoryBuffer`` objects, the config, the
optimizer state), so ``--resume`` and ``load_from`` fail with an ``UnpicklingError``.
:func:`allow_trusted_checkpoints` re-registers mmengine's local-file scheme with a loader that
passes ``weights_only=False``. Only call it for checkpoints you trust (your own work dirs):
unpickling can run arbitrary code. ``tools/train.py`` and ``tools/test.py`` use it with
``--trust-checkpoint``.

:func:`use_weights_only_checkpoints` registers the safe loader instead,
:func:`load_from_local_weights_only`: ``weights_only=True`` with an allowlist of the few non-tensor
types an mmengine checkpoint holds (enough for ``--resume``: message hub, optimizer and scheduler
states), and errors that name the file. Both tools use it by default.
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


def _safe_globals() -> list:
    """What a weights-only load of an mmengine checkpoint must accept beyond tensors and plain
    containers: the message hub's ``HistoryBuffer`` and the numpy arrays, dtypes and scalars in it.

    A ``HistoryBuffer`` pickles its statistics methods (``HistoryBuffer.mean``, ...) through
    ``builtins.getattr``; that name is mapped to :func:`_history_buffer_method`, which looks up only
    the public methods of ``HistoryBuffer`` and refuses every other attribute.
    """
    import importlib

    import numpy as np
    from mmengine.logging import HistoryBuffer
    multiarray = importlib.import_module('numpy.core.multiarray' if int(np.__version__.split('.')[0]) < 2
                                         else 'numpy._core.multiarray')
    dtypes = {type(np.dtype(c)) for c in '?bBhHiIlLqQefdgFDG'}
    return [HistoryBuffer, multiarray._reconstruct, multiarray.scalar, np.ndarray, np.dtype, *dtypes,
            (_history_buffer_method, 'builtins.getattr')]


def _history_buffer_method(obj: Any, name: str, *default: Any) -> Any:
    """``getattr`` for a weights-only load: a public method of ``HistoryBuffer`` and nothing else."""
    import pickle

    from mmengine.logging import HistoryBuffer
    if obj is HistoryBuffer and isinstance(name, str) and not name.startswith('_') and \
            inspect.isfunction(getattr(HistoryBuffer, name, None)):
        return getattr(HistoryBuffer, name)
    raise pickle.UnpicklingError(f'Unsupported global: getattr({type(obj).__name__}, {name!r}) '
                                 '(only HistoryBuffer methods are allowed)')


def load_from_local_weights_only(filename: str, map_location: str | torch.device | Callable | None = None) -> Any:
    """mmengine's ``load_from_local`` with ``weights_only=True``: tensors, plain containers, numbers,
    strings and the types of :func:`_safe_globals`; anything else in the file (code to run when it is
    unpickled) is refused.

    Raises :class:`~shelfocc.fileio.InputError` naming the file when it is missing, is not a regular
    file, cannot be read as a checkpoint, or holds objects a weights-only load refuses.
    """
    from shelfocc.fileio import InputError
    filename = osp.expanduser(filename)
    if not osp.isfile(filename):
        what = 'a directory' if osp.isdir(filename) else 'a dangling symbolic link' if osp.islink(filename) \
            else 'not found'
        raise InputError(f'{filename}: checkpoint {what}')
    try:
        with torch.serialization.safe_globals(_safe_globals()):
            return torch.load(filename, map_location=map_location, weights_only=True)
    except OSError as e:
        raise InputError(f'{filename}: cannot read the checkpoint ({e.strerror or e})') from None
    except Exception as e:  # noqa: BLE001 - a damaged file raises many kinds of error
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        glob = next((ln for ln in lines if 'Unsupported global' in ln), None)
        if glob:            # a well-formed pickle that names code to run
            raise InputError(f'{filename}: holds objects a weights-only load refuses ({glob}); load it with '
                             '--trust-checkpoint only if you trust its source (unpickling runs code)') from None
        why = next((ln for ln in lines if ln.startswith('Unsupported')), lines[0] if lines else '')
        raise InputError(f'{filename}: not a readable checkpoint ({type(e).__name__}: {why[:200]})') from None


def use_weights_only_checkpoints() -> None:
    """Make mmengine load local checkpoints with :func:`load_from_local_weights_only` (idempotent)."""
    CheckpointLoader.register_scheme(prefixes='', loader=load_from_local_weights_only, force=True)
