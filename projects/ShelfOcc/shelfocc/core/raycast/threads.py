"""Numba thread handling of the ray kernels' Python entry points."""
from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numba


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
