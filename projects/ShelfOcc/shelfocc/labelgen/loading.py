"""Loading a scene's views on several threads: the file decoding and numpy work of one view overlap another's."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numba

from shelfocc.fileio.infos import CameraView, Frame

V = TypeVar('V')


def threading_layer() -> str:
    """numba's threading layer in use (``'omp'``, ``'tbb'``, ``'workqueue'``), or ``''`` when no parallel
    kernel has run yet."""
    try:
        return numba.threading_layer()
    except ValueError:
        return ''


def load_views(load_view: Callable[[Frame, CameraView], V], frames: Sequence[Frame],
               progress: Callable[[int], object] | None = None, workers: int | None = None) -> list[list[V]]:
    """``[[load_view(frame, camera) per camera] per frame]``, the same views in the same order whatever the threads.

    The first frame loads in the calling thread; the others on ``workers`` threads (default
    ``numba.get_num_threads()``), where
    numba's threading layer is thread-safe (``omp`` or ``tbb``; ``workqueue`` is not, and they load serially):
    ``load_view`` runs parallel numba kernels. ``progress(1)`` once per loaded frame, in order. An error of a view
    (a bad file's ``InputError``) is raised and cancels the loads not started.
    """
    views: list[list[V]] = []
    if not frames:
        return views
    views.append([load_view(frames[0], c) for c in frames[0].cameras])  # also starts numba's threads
    if progress is not None:
        progress(1)
    workers = min(max(1, numba.get_num_threads() if workers is None else int(workers)),
                  sum(len(f.cameras) for f in frames[1:]))
    if workers <= 1 or threading_layer() not in ('omp', 'tbb'):
        for f in frames[1:]:
            views.append([load_view(f, c) for c in f.cameras])
            if progress is not None:
                progress(1)
        return views
    pool = ThreadPoolExecutor(workers, thread_name_prefix='shelfocc-load')
    try:
        futures = [[pool.submit(load_view, f, c) for c in f.cameras] for f in frames[1:]]
        for fut in futures:
            views.append([x.result() for x in fut])
            if progress is not None:
                progress(1)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return views
