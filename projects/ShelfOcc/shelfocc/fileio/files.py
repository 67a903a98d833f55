"""File I/O shared by every tool: atomic writes, Occ3D label files, depth and semantic caches.

Every writer writes to a temporary name in the destination folder and renames it into place, so an
interrupted run never leaves a half-written file under the final name. The file gets the mode a plain
``open(path, 'w')`` would give it (``0o666`` less the process umask), so labels written on a shared
machine are as readable by the team as any other file of the user's.
"""
from __future__ import annotations

import contextlib
import io as _io
import json
import logging
import math
import os
import pickle
import tempfile
import zipfile
import zlib
from collections.abc import Iterator
from typing import IO, Any

import numpy as np

from shelfocc.core.classes import IGNORE, NUM_CLASSES, NUM_SEMANTIC
from shelfocc.core.occ3d_io import OCC3D_SHAPE, check_labels

logger = logging.getLogger(__name__)


class InputError(ValueError):
    """Bad input data; the message names the file (and scene/frame/camera where known)."""


#: What ``np.load`` of a damaged ``.npz`` raises: empty (EOFError), truncated or bit-flipped (the zip's
#: CRC: BadZipFile; a compressed member: zlib.error), random bytes (ValueError), unreadable (OSError).
NPZ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


def current_umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux ``/proc``)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('Umask:'):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)   # elsewhere: the classic set-and-restore (briefly process-wide)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str, mode: str = 'wb') -> Iterator[IO]:
    """Open a temporary file beside ``path`` and rename it to ``path`` when the block succeeds.

    ``tempfile.mkstemp`` creates the temporary file with mode ``0o600``; it is set to
    ``0o666 & ~umask`` before the rename, as a plain ``open`` would create it. A failure removes the
    temporary file; an ``OSError`` that names no file (``ENOSPC`` from a write) is raised again with
    ``path`` as its file name, so the error says which file could not be written.
    """
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix='.' + os.path.basename(path) + '.', suffix='.tmp')
    try:
        if hasattr(os, 'fchmod'):
            os.fchmod(fd, 0o666 & ~current_umask())
        else:                                                   # Windows: no fchmod
            os.chmod(tmp, 0o666 & ~current_umask())
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        if isinstance(e, OSError) and e.filename is None and e.errno is not None:
            # a failed write (a full disk: ENOSPC) names no file; name the one being written
            raise OSError(e.errno, e.strerror or str(e), path) from e
        raise


def write_bytes(path: str, data: bytes) -> None:
    with atomic_path(path, 'wb') as f:
        f.write(data)


def write_json(path: str, obj: Any) -> None:
    """Write ``obj`` as strict JSON: NaN and infinite floats become ``null`` (bare ``NaN`` is not
    JSON, and strict parsers reject it); numpy scalars and arrays become numbers and lists."""
    text = json.dumps(_finite_or_none(obj), indent=2, sort_keys=True, default=_json_default,
                      allow_nan=False)
    with atomic_path(path, 'w') as f:
        f.write(text + '\n')


def _finite_or_none(o: Any) -> Any:
    """``o`` with every non-finite float (also in numpy scalars and arrays) replaced by ``None``."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite_or_none(v) for k, v in o.items()}
    if isinstance(o, (list, tuple, set)):
        return [_finite_or_none(v) for v in o]
    if isinstance(o, np.ndarray):
        return _finite_or_none(o.tolist())
    if isinstance(o, np.generic):
        return _finite_or_none(o.item())
    return o


def load_json(path: str, what: str = 'JSON file') -> Any:
    """The parsed JSON of ``path``; raises :class:`InputError` ``<path>: <what> not found`` or
    ``<path>: not valid JSON (<why>)``."""
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        raise InputError(f'{path}: {what} not found') from None
    except json.JSONDecodeError as e:
        raise InputError(f'{path}: not valid JSON ({e})') from None
    except UnicodeDecodeError as e:
        raise InputError(f'{path}: not valid JSON (not UTF-8 text: {e.reason} at byte {e.start})') from None
    except OSError as e:       # a directory, no read permission
        raise InputError(f'{path}: cannot read the {what} ({e.strerror or e})') from None


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set)):
        return list(o)
    raise TypeError(f'not JSON serialisable: {type(o).__name__}')


def write_pickle(path: str, obj: Any) -> None:
    with atomic_path(path, 'wb') as f:
        pickle.dump(obj, f, protocol=4)


def load_pickle(path: str) -> Any:
    """The object in the pickle ``path``; raises :class:`InputError` naming the file when it is
    missing, unreadable or not a pickle.

    Unpickling runs code named by the file: load only pickles you trust (README "Reliability").
    """
    try:
        with open(path, 'rb') as f:
            return pickle.load(f)  # noqa: S301 - trusted input, stated in the README
    except FileNotFoundError:
        raise InputError(f'{path}: file not found') from None
    except OSError as e:       # a directory, no read permission
        raise InputError(f'{path}: cannot read the file ({e.strerror or e})') from None
    except Exception as e:     # noqa: BLE001 - damaged pickle bytes raise almost any error
        raise InputError(f'{path}: not a readable pickle ({type(e).__name__}: {e})') from None


def save_npz(path: str, compress: bool = True, **arrays: np.ndarray) -> None:
    """Write ``arrays`` to ``path`` (.npz) atomically."""
    buf = _io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    write_bytes(path, buf.getvalue())


def save_labels(path: str, semantics: np.ndarray, mask_camera: np.ndarray, mask_lidar: np.ndarray,
                num_classes: int = NUM_CLASSES) -> None:
    """Write an Occ3D ``labels.npz`` (uint8 ``semantics``, ``mask_lidar``, ``mask_camera``); ``num_classes``
    bounds the labels (free included; 18 for Occ3D-nuScenes)."""
    lab = check_labels(dict(semantics=semantics, mask_camera=mask_camera, mask_lidar=mask_lidar),
                       shape=np.shape(semantics), where=path, num_classes=num_classes)
    save_npz(path, **lab)


def load_labels(path: str, shape: tuple[int, ...] = OCC3D_SHAPE, num_classes: int = NUM_CLASSES) -> dict:
    """Read and validate an Occ3D ``labels.npz`` of ``shape`` with labels below ``num_classes``;
    raises :class:`InputError` naming the file."""
    try:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError(f'{path}: label file not found') from None
    except NPZ_ERRORS as e:
        raise InputError(f'{path}: unreadable label file ({e})') from None
    try:
        return check_labels(data, shape=shape, where=path, num_classes=num_classes)
    except (KeyError, ValueError) as e:
        raise InputError(str(e).strip('"')) from None


def load_depth(path: str, where: str = '') -> tuple[np.ndarray, np.ndarray | None]:
    """Read a depth cache file: ``(depth (H, W) float32, conf (H, W) float32 or None)``.

    Non-finite and non-positive depths are invalid (they stay in the array; callers mask them). A map
    without a single valid depth (e.g. all NaN) is logged as a warning naming the file: it is read,
    but the camera adds nothing.
    """
    tag = f'{where}: ' if where else ''
    try:
        with np.load(path) as z:
            names = list(z.files)
            depth = z['depth'] if 'depth' in names else None
            conf = z['conf'] if 'conf' in z.files else None
    except FileNotFoundError:
        raise InputError(f'{tag}{path}: depth file not found') from None
    except NPZ_ERRORS as e:
        raise InputError(f'{tag}{path}: unreadable depth file ({e})') from None
    if depth is None:
        raise InputError(f'{tag}{path}: no "depth" array (has {names})')
    if depth.ndim != 2:
        raise InputError(f'{tag}{path}: depth must be (H, W), got shape {depth.shape}')
    if not np.issubdtype(depth.dtype, np.floating):
        raise InputError(f'{tag}{path}: depth must be float32 metres, got dtype {depth.dtype}')
    if conf is not None and conf.shape != depth.shape:
        raise InputError(f'{tag}{path}: conf shape {conf.shape} != depth shape {depth.shape}')
    with np.errstate(invalid='ignore'):
        if not np.any(np.isfinite(depth) & (depth > 0)):
            logger.warning('%s%s: no valid depth pixel (all NaN, infinite or <= 0); this camera adds nothing',
                           tag, path)
    return depth.astype(np.float32, copy=False), (None if conf is None else conf.astype(np.float32))


def save_depth(path: str, depth: np.ndarray, conf: np.ndarray | None = None, compress: bool = False) -> None:
    """Write a depth cache file (float32 ``depth`` and optional ``conf``), atomically.

    Uncompressed by default: float maps shrink little under zlib, and decompression would dominate
    the label engine's loading time.
    """
    arrays = {'depth': np.asarray(depth, dtype=np.float32)}
    if conf is not None:
        arrays['conf'] = np.asarray(conf, dtype=np.float32)
    save_npz(path, compress=compress, **arrays)


def load_semantics(path: str, where: str = '', num_ids: int = NUM_SEMANTIC, free: int | None = None) -> np.ndarray:
    """Read a semantic cache PNG: ``(H, W) uint8`` class ids ``0 .. num_ids - 1`` (Occ3D-nuScenes:
    0..16), 255 = no class; a ``free`` id below ``num_ids`` (a class list whose free label is not
    the last) is refused too."""
    import cv2
    tag = f'{where}: ' if where else ''
    if not os.path.isfile(path):
        raise InputError(f'{tag}{path}: semantic file not found')
    sem = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if sem is None:
        raise InputError(f'{tag}{path}: unreadable semantic PNG')
    if sem.ndim != 2 or sem.dtype != np.uint8:
        raise InputError(f'{tag}{path}: semantics must be a single-channel uint8 PNG, '
                         f'got shape {sem.shape} dtype {sem.dtype}')
    bad = ((sem >= num_ids) | (sem == (IGNORE if free is None else free))) & (sem != IGNORE)
    if bad.any():
        vals = np.unique(sem[bad])[:8].tolist()
        free_note = f' (free {free} is no pixel class)' if free is not None and free < num_ids else ''
        raise InputError(f'{tag}{path}: class ids {vals} outside 0..{num_ids - 1} and 255{free_note}')
    return sem


def load_instances(path: str, where: str = '', shape: tuple | None = None) -> np.ndarray:
    """Read an instance-id cache PNG: ``(H, W) uint16``, one id per kept mask, 0 = none.

    ``shape``: the ``(H, W)`` its class map has; a different size is an error naming both."""
    import cv2
    tag = f'{where}: ' if where else ''
    if not os.path.isfile(path):
        what = 'a directory where a file should be' if os.path.isdir(path) else 'instance file not found'
        raise InputError(f'{tag}{path}: {what}')
    inst = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if inst is None:
        raise InputError(f'{tag}{path}: unreadable instance PNG')
    if inst.ndim != 2 or inst.dtype not in (np.uint8, np.uint16):
        raise InputError(f'{tag}{path}: instance ids must be a single-channel uint16 PNG, '
                         f'got shape {inst.shape} dtype {inst.dtype}')
    if shape is not None and inst.shape != tuple(shape):
        raise InputError(f'{tag}{path}: instance map is {inst.shape[1]}x{inst.shape[0]} but its class map is '
                         f'{shape[1]}x{shape[0]}')
    return inst.astype(np.uint16, copy=False)


def save_instances(path: str, inst: np.ndarray) -> None:
    """Write an instance-id map as a ``uint16`` PNG (atomically, see :func:`write_bytes`)."""
    import cv2
    inst = np.asarray(inst)
    if inst.ndim != 2 or inst.min(initial=0) < 0 or inst.max(initial=0) > 65535:
        raise ValueError(f'{path}: instance ids must be a 2-D array of 0..65535')
    ok, buf = cv2.imencode('.png', inst.astype(np.uint16))
    if not ok:
        raise OSError(f'{path}: PNG encoding failed')
    write_bytes(path, buf.tobytes())


def save_semantics(path: str, sem: np.ndarray) -> None:
    import cv2
    sem = np.asarray(sem, dtype=np.uint8)
    ok, buf = cv2.imencode('.png', sem)
    if not ok:
        raise OSError(f'{path}: PNG encoding failed')
    write_bytes(path, buf.tobytes())


def image_size(path: str) -> tuple[int, int]:
    """``(height, width)`` of an image file, read from its header where possible."""
    import cv2
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f'{path}: image not found or unreadable')
    return int(img.shape[0]), int(img.shape[1])
