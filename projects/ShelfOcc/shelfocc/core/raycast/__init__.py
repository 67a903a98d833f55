"""Exact voxel ray traversal (Amanatides & Woo) kernels: ray counting, visibility, first hits.

All three kernels walk the voxels a straight segment crosses with the 3D DDA of Amanatides & Woo
("A fast voxel traversal algorithm for ray tracing", 1987), compiled with numba, through one walk
set-up and one stepping routine (:mod:`~shelfocc.core.raycast.walk`, which states the traversal
and tie rules they share). One module per algorithm:

* :mod:`~shelfocc.core.raycast.walk`: clipping to the grid box, walk start, the DDA step.
* :mod:`~shelfocc.core.raycast.counting`: :func:`count_ray_traversals`, passes and hits per voxel
  with the tolerance band before the end point.
* :mod:`~shelfocc.core.raycast.visibility`: :func:`camera_visibility`, with the walk-skipping tests
  of :mod:`~shelfocc.core.raycast.shortcuts` (the cameras' cone classes, known occluders).
* :mod:`~shelfocc.core.raycast.first_hit`: :func:`cast_first_hit`.
* :mod:`~shelfocc.core.raycast.tsdf`: :func:`~shelfocc.core.raycast.tsdf.fuse_tsdf`, a truncated
  signed distance fused along every ray (the ``tsdf`` static fusion), its surface and noise estimate.
* :mod:`~shelfocc.core.raycast.threads`, :mod:`~shelfocc.core.raycast.checks`: numba thread
  handling (and the per-thread sums kept between calls, :func:`release_scratch` lets go of them) and
  input checks of the entry points.

Performance notes (numba, ``cache=True``; the first call in a fresh checkout compiles for ~15 s):
``count_ray_traversals`` walks ~300 M voxel steps per second per core (bench_raycast), parallel over interleaved
blocks of rays, one pair of count buffers per extra thread; ``camera_visibility`` walks each
voxel-to-camera segment backwards from the voxel, so occluded voxels stop at their occluder after a
few steps, skips the walk of a segment that runs deep through an occluder already met (the same
voxel's earlier walks, or a per-camera cache of occluders by image bin), and stops a walk once it is
in a voxel from which every segment to the camera is free (same answers as walking every segment);
``cast_first_hit`` is parallel over blocks of rays. See ``benchmarks/README.md``.

numba's on-disk cache keys each compiled kernel on its own source file only: after editing
``walk.py`` (or ``shortcuts.py``), delete this package's ``__pycache__`` so that the kernels of the
other modules, which inline those helpers, are recompiled (the test session does this itself:
``tests/conftest.py`` drops caches older than these sources). An installed release is unaffected:
every file of a new version is new.
"""
# the private walk helpers are re-exported as before the split into modules: tests/core/test_raycast.py
# builds its reference kernels from them
from shelfocc.core.raycast.counting import count_ray_traversals
from shelfocc.core.raycast.first_hit import cast_first_hit
from shelfocc.core.raycast.shortcuts import _DEEP, _cone_classes, _passes_deep  # noqa: F401
from shelfocc.core.raycast.threads import release_scratch
from shelfocc.core.raycast.visibility import camera_visibility
from shelfocc.core.raycast.walk import (  # noqa: F401
    _BIG,
    _INF,
    _clamp_index,
    _first_tmax,
    _setup,
    _sign,
    _step,
    _walk_start,
)

__all__ = ['camera_visibility', 'cast_first_hit', 'count_ray_traversals', 'release_scratch']
