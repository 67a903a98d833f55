"""Numba thread handling of the ray kernels' Python entry points, and the per-thread count buffers they add into."""
from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numba
import numpy as np
from numba import njit, prange

#: the largest per-thread count buffer kept between calls (bytes); larger ones are allocated per call
SCRATCH_MAX_BYTES = 128 << 20
_scratch_lock = threading.Lock()
_scratch: list = [None]  # the kept buffer (flat int32), or None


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
def thread_counts(parts: int, n: int) -> Iterator[np.ndarray]:
    """A zeroed ``(parts, 2, n) int32`` buffer for the block: the count buffers of a kernel's extra threads.

    The last such buffer of at most :data:`SCRATCH_MAX_BYTES` is kept for the next call and zeroed in place
    (in parallel): a fresh one is a first write to memory the process has just been given, page by page, and
    those page faults fall on the thread that counts into it (~15 ms for the 23 MB of a 2.9 M-voxel grid
    here, 3-6 % of a two-thread count of 5.4 M rays). A call while another holds the kept buffer (another
    Python thread) gets a fresh one."""
    need = int(parts) * 2 * int(n)
    if need == 0:
        yield np.zeros((int(parts), 2, int(n)), np.int32)
        return
    if not _scratch_lock.acquire(blocking=False):
        yield np.zeros((int(parts), 2, int(n)), np.int32)
        return
    try:
        buf = _scratch[0]
        if buf is None or buf.size < need:
            _scratch[0] = None  # let go of the smaller one first
            buf = np.empty(need, np.int32)
            if buf.nbytes <= SCRATCH_MAX_BYTES:
                _scratch[0] = buf
        view = buf[:need]
        _zero(view)
        yield view.reshape(int(parts), 2, int(n))
    finally:
        _scratch_lock.release()


def release_thread_counts() -> None:
    """Let go of the kept count buffer (:func:`thread_counts`)."""
    with _scratch_lock:
        _scratch[0] = None
