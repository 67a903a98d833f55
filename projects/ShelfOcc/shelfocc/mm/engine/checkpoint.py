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

Both loaders first check the file's CRC-32s (:func:`check_checkpoint_crc`): ``torch.load`` does not
(PyTorch reads its zip container without checking them), so a checkpoint with flipped bits would
otherwise load silently with wrong weights. What is detected: every change to the bytes of a member
of the zip container torch writes (the pickle, each tensor's storage, the version records): CRC-32
catches every error of up to 3 bits and every burst of up to 32 bits in a member, and misses any
other change with probability 2^-32; and damage to the zip directory that makes it unreadable. Not
detected: checkpoints in torch's legacy (pre-1.6, non-zip) format, which carry no checksum; files
written with ``torch.serialization.set_crc32_options(False)`` (their CRC-32 fields are 0: the check
is skipped with a warning); flips in zip metadata torch never reads (time stamps, the padding that
aligns storages); and a file replaced whole by another valid checkpoint.
"""
from __future__ import annotations

import inspect
import logging
import os.path as osp
import zipfile
import zlib
from collections.abc import Callable
from typing import Any

import torch
from mmengine.runner.checkpoint import CheckpointLoader

logger = logging.getLogger(__name__)


def check_checkpoint_crc(filename: str) -> None:
    """Check every member of a zip-format torch checkpoint against its CRC-32 (reads the file once).

    Raises :class:`~shelfocc.fileio.InputError` naming the file and the damaged member. A file that is
    not a zip (the legacy format, or not a checkpoint at all: ``torch.load`` reports it) and one
    written without CRC-32s (every field 0, ``set_crc32_options(False)``) are not checked.
    """
    from shelfocc.fileio import InputError
    if not zipfile.is_zipfile(filename):
        return
    try:
        with zipfile.ZipFile(filename) as z:
            infos = [i for i in z.infolist() if i.file_size]
            if infos and all(i.CRC == 0 for i in infos):
                logger.warning('%s: written without CRC-32s; damaged bytes cannot be detected', filename)
                return
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error) as e:
        raise InputError(f'{filename}: damaged checkpoint (its zip container does not read: {e})') from None
    if bad is not None:
        raise InputError(f'{filename}: damaged checkpoint: {bad} fails its CRC-32 check (flipped or overwritten '
                         'bytes); use another copy') from None


def load_from_local_trusted(filename: str, map_location: str | torch.device | Callable | None = None) -> Any:
    """mmengine's ``load_from_local`` with ``weights_only=False`` (trusted files only), after
    :func:`check_checkpoint_crc`."""
    filename = osp.expanduser(filename)
    if not osp.isfile(filename):
        raise FileNotFoundError(f'{filename} can not be found.')
    check_checkpoint_crc(filename)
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
    file, fails :func:`check_checkpoint_crc`, cannot be read as a checkpoint, or holds objects a
    weights-only load refuses.
    """
    from shelfocc.fileio import InputError
    filename = osp.expanduser(filename)
    if not osp.isfile(filename):
        what = 'a directory' if osp.isdir(filename) else 'a dangling symbolic link' if osp.islink(filename) \
            else 'not found'
        raise InputError(f'{filename}: checkpoint {what}')
    try:
        check_checkpoint_crc(filename)
    except PermissionError as e:
        raise InputError(f'{filename}: cannot read the checkpoint ({e.strerror or e})') from None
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
