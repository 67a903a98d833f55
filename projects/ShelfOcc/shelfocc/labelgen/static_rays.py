"""The pixel rays of the static fusion, built once per scene group and shared by its stages.

The depth self-calibration (``SceneLabeler.calibrate_depth``) and the static fusion
(``SceneLabeler.static_points``: ray counts, front test, tsdf) walk the same rays; the calibration only
moves the end points of the images it rescales along their rays. :class:`StaticRays` holds the rays of a
list of views with each view's segment, so that the calibration rescales a view and its segment of the
rays with the same float32 arithmetic (:meth:`StaticRays.scale_view`), and the fusion reuses them instead
of concatenating every view again. Frames: the global frame of the views (:mod:`shelfocc.core.geometry`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from shelfocc.labelgen.labeler import ViewPoints


def _scaled(origin: np.ndarray, points: np.ndarray, factor: float) -> np.ndarray:
    """``(N, 3) float32`` end points moved along their rays from ``origin`` by the depth ``factor``."""
    o = origin.astype(np.float32)
    return (o + np.float32(factor) * (points - o)).astype(np.float32)


def _refs(v: ViewPoints, carve_dynamic: bool) -> tuple:
    """The arrays of view ``v`` its rays are made of (compared by identity)."""
    return v.points, v.band, v.carve, v.dynamic, v.cos, carve_dynamic


@dataclass
class StaticRays:
    """Every pixel ray of a list of views (see ``SceneLabeler._static_rays`` for which).

    ``ends (N, 3) float32``, ``ids (N,) int32`` view index, ``hit (N,) bool`` the end is a static hit,
    ``bands (N,) float32`` grazing bands, ``cos (N,) float32`` or None where a view carries none; per view
    ``start`` and ``n_pts``: where its point rays begin in the arrays and how many there are (its rays
    cut at ``max_depth`` follow them). Nothing but :meth:`scale_view` may write into the views' arrays.
    """
    ends: np.ndarray
    ids: np.ndarray
    hit: np.ndarray
    bands: np.ndarray
    cos: np.ndarray | None
    start: np.ndarray
    n_pts: np.ndarray
    refs: list

    @classmethod
    def build(cls, flat_views: list[ViewPoints], carve_dynamic: bool) -> StaticRays:
        """The rays of ``flat_views``: their static ends confirm or sample the surface, their dynamic ones
        only carve (``carve_dynamic``; left out otherwise), then their rays cut at ``max_depth`` (carve only).

        With ``carve_dynamic`` each view's ``points``, ``band`` and ``cos`` become its segments of the rays'
        arrays (the same values, no second copy of every end point); :meth:`scale_view` writes into them."""
        sels = [None if carve_dynamic else ~v.dynamic for v in flat_views]
        n_pts = np.array([len(v.points) if s is None else int(s.sum()) for v, s in zip(flat_views, sels)], np.int64)
        n_all = n_pts + np.array([len(v.carve) for v in flat_views], np.int64)
        start = np.zeros(len(flat_views), np.int64)
        start[1:] = np.cumsum(n_all)[:-1]
        total = int(n_all.sum())
        has_cos = all(v.cos is not None for v in flat_views)
        rays = cls(ends=np.empty((total, 3), np.float32), ids=np.empty(total, np.int32), hit=np.empty(total, bool),
                   bands=np.empty(total, np.float32), cos=np.empty(total, np.float32) if has_cos else None,
                   start=start, n_pts=n_pts, refs=[])
        # filled view by view; with carve_dynamic each view's arrays are replaced by their segments as it is
        # copied, so that its own arrays are freed before the next view's (no second copy of every ray at once)
        for i, (v, sel) in enumerate(zip(flat_views, sels)):
            a, n, k = int(start[i]), int(n_pts[i]), len(v.carve)
            seg, cut = slice(a, a + n), slice(a + n, a + n + k)
            rays.ends[seg] = v.points if sel is None else v.points[sel]
            rays.ends[cut] = v.carve
            rays.ids[a:a + n + k] = i
            rays.hit[seg] = ~v.dynamic if sel is None else True
            rays.hit[cut] = False
            rays.bands[seg] = v.band if sel is None else v.band[sel]
            rays.bands[cut] = 0
            if has_cos:
                rays.cos[seg] = v.cos if sel is None else v.cos[sel]
                rays.cos[cut] = 1
            if carve_dynamic:  # every point of the view is a ray end: it keeps its segment, not a copy of it
                v.points, v.band = rays.ends[seg], rays.bands[seg]
                if has_cos:
                    v.cos = rays.cos[seg]
        rays.refs = [_refs(v, carve_dynamic) for v in flat_views]
        return rays

    def matches(self, flat_views: list[ViewPoints], carve_dynamic: bool) -> bool:
        """Whether these are still the rays of ``flat_views``: the same views with the same arrays (by
        identity; the engine replaces a view's arrays, it does not write into them after building its rays)."""
        return len(flat_views) == len(self.refs) and all(
            all(a is b for a, b in zip(_refs(v, carve_dynamic), r)) for v, r in zip(flat_views, self.refs))

    def scale_view(self, i: int, v: ViewPoints, factor: float) -> None:
        """Scale view ``i``'s depths by ``factor`` (``v``: that view, updated in place: end points moved along
        their rays from the camera centre, bands scaled) and its point rays the same way (bit for bit)."""
        if factor == 1.0:
            return
        a, n = int(self.start[i]), int(self.n_pts[i])
        points = _scaled(v.origin, v.points, factor)
        band = (v.band * np.float32(factor)).astype(np.float32)
        if self.refs[i][-1]:  # the view's arrays are its segments of the rays (see build)
            self.ends[a:a + n], self.bands[a:a + n] = points, band
            return
        v.points, v.band = points, band
        self.ends[a:a + n], self.bands[a:a + n] = points[~v.dynamic], band[~v.dynamic]
        self.refs[i] = _refs(v, False)

    def end_of_class(self, flat_views: list[ViewPoints], lut: np.ndarray) -> np.ndarray:
        """``(N,) bool`` the rays whose end is a point of a class ``lut`` (``(256,) bool``) selects; the rays cut
        at ``max_depth`` have no class (False)."""
        out = np.zeros(len(self.ends), bool)
        for i, v in enumerate(flat_views):
            a, n = int(self.start[i]), int(self.n_pts[i])
            out[a:a + n] = lut[v.labels if self.refs[i][-1] else v.labels[~v.dynamic]]
        return out

    def arrays(self) -> tuple:
        """``(ends, ids, hit, bands, cos)``."""
        return self.ends, self.ids, self.hit, self.bands, self.cos
