"""Process memory of the label engine: freed arrays go back to the system.

Labelling a scene allocates and frees thousands of arrays of one to a few tens of MiB (each view's
depth, masks and points at load, the per-chunk temporaries of the fusion). glibc serves allocations above
its mmap threshold with their own mappings, which a free returns at once; below it they come from the heap,
whose freed holes stay resident. The threshold starts at 128 KiB but rises with every freed mapping, up
to 32 MiB, so after the first few arrays most of the engine's arrays come from the heap: at 450x800
(40 frames, 6 cameras) the engine of commit c0c0952 peaked at 5.2 GiB, and at 4.1 GiB with the threshold
fixed (``MALLOC_MMAP_THRESHOLD_=262144``, the same labels). :func:`return_freed_arrays` fixes it at 1 MiB
(which also stops its rise) for label runs. It is glibc's ``mallopt``; elsewhere, or where the user set
``MALLOC_MMAP_THRESHOLD_``, it does nothing.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os

logger = logging.getLogger(__name__)

#: glibc's mallopt parameter number of the mmap threshold (malloc.h)
_M_MMAP_THRESHOLD = -3
#: allocations of at least this many bytes get mappings of their own (returned to the system when freed)
MMAP_THRESHOLD = 1 << 20

_done = False


def return_freed_arrays(threshold: int = MMAP_THRESHOLD) -> bool:
    """Fix glibc's mmap threshold at ``threshold`` bytes for this process (once; idempotent).

    Returns whether the threshold was set (False off glibc, or where ``MALLOC_MMAP_THRESHOLD_`` is set).
    """
    global _done
    if _done:
        return True
    if 'MALLOC_MMAP_THRESHOLD_' in os.environ:  # the user's own setting wins
        return False
    name = ctypes.util.find_library('c')
    try:
        libc = ctypes.CDLL(name) if name else None
        mallopt = getattr(libc, 'mallopt', None)
    except OSError:
        mallopt = None
    if mallopt is None or not getattr(libc, 'gnu_get_libc_version', None):
        return False
    _done = bool(mallopt(_M_MMAP_THRESHOLD, int(threshold)))
    if not _done:
        logger.debug('mallopt(M_MMAP_THRESHOLD, %d) refused', threshold)
    return _done
