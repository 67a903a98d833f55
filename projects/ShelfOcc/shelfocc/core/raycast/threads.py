"""Numba thread handling of the ray kernels' Python entry points, and the per-thread sums they add into."""
from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numba
import numpy as np
from numba import njit, prange

#: the largest scratch buffer kept between calls, per use (bytes); larger ones are allocated per call
SCRATCH_MAX_BYTES = 128 << 20
_scratch_locks: dict = {}  # use -> lock
_scratch: dict = {}  # use -> the kept buffer (flat), absent when none is kept
_registry_lock = threading.Lock()


def _resolve_threads(num_threads: int | None) -> int:
    """Numba threads for a kernel call: numba's current setting for ``None``, else ``num_threads``
    capped at ``NUMBA_NUM_THREADS``."""
    if num_threads is None:
        return numba.get_num_threads()
    num_threads = int(num_threads)
    if num_threads < 1:
        raise ValueError(f'num_threads must be >= 1, got {num_threads}')
    return min(num_threads, numba.config.NUMBA_NUM_THREADS)


@contextlib.contextmanager
def _numba_threads(threads: int) -> Iterator[None]:
    """Run the block with numba's thread count (of the calling thread) set to ``threads`` (already
    resolved, see :func:`_resolve_threads`), and restore the previous count after it."""
    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(prev)


@njit(cache=True, parallel=True)
def _zero(buf):
    for i in prange(buf.shape[0]):
        buf[i] = 0


@contextlib.contextmanager
def kept_zeros(use: str, shape: tuple, dtype: np.dtype | type) -> Iterator[np.ndarray]:
    """A zeroed array of ``shape`` and ``dtype`` for the block: a kernel's per-thread sums (``use`` names them).

    The last buffer of each ``use`` of at most :data:`SCRATCH_MAX_BYTES` is kept for the next call and zeroed in
    place (in parallel): a fresh one is a first write to memory the process has just been given, page by page,
    and those page faults fall on the threads that add into it (~15 ms for the 23 MB of a two-thread count on a
    2.9 M-voxel grid here, 3-6 % of that call). A call while another holds the ``use``'s buffer (another Python
    thread) gets a fresh one. The array is only valid inside the block."""
    dtype = np.dtype(dtype)
    shape = tuple(int(v) for v in shape)
    need = int(np.prod(shape, dtype=np.int64))
    with _registry_lock:
        lock = _scratch_locks.setdefault(use, threading.Lock())
    if need == 0 or not lock.acquire(blocking=False):
        yield np.zeros(shape, dtype)
        return
    try:
        buf = _scratch.get(use)
        if buf is None or buf.dtype != dtype or buf.size < need:
            _scratch.pop(use, None)  # let go of the smaller one first
            buf = np.empty(need, dtype)
            if buf.nbytes <= SCRATCH_MAX_BYTES:
                _scratch[use] = buf
        view = buf[:need]
        _zero(view)
        yield view.reshape(shape)
    finally:
        lock.release()


def thread_counts(parts: int, n: int) -> contextlib.AbstractContextManager[np.ndarray]:
    """``kept_zeros`` of the ``(parts, 2, n) int32`` pass and hit counts of a counting kernel's extra threads."""
    return kept_zeros('counts', (parts, 2, n), np.int32)


def release_scratch() -> None:
    """Let go of every kept scratch buffer (:func:`kept_zeros`)."""
    with _registry_lock:
        for use, lock in _scratch_locks.items():
            with lock:
                _scratch.pop(use, None)
