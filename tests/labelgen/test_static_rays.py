"""The engine's memory layout does not change its data: the scene's rays built view by view are the
concatenation of the views' rays, and a view reduced for the per-frame stage keeps exactly what that
stage reads (its dynamic points and its lattice rays)."""
import copy

import numpy as np
import pytest

from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.config import build_config
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.labelgen.motion import lattice_rays
from shelfocc.labelgen.static_rays import StaticRays

from . import toy_scene as ts


def _views(root):
    info = ts.make_scene(str(root), n_frames=3, with_car=True)
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(root)).values()))
    lab = SceneLabeler(build_config(None, None), str(root / 'depth'), str(root / 'sem'))
    return [lab.load_view(f, c) for f in frames for c in f.cameras]


def _concatenated(views, carve_dynamic):
    """The rays of ``views`` by plain concatenation (the layout StaticRays.build must produce)."""
    parts = {k: [] for k in ('ends', 'ids', 'hit', 'bands', 'cos', 'labels')}
    for i, v in enumerate(views):
        sel = np.ones(len(v.points), bool) if carve_dynamic else ~v.dynamic
        k = len(v.carve)
        parts['ends'] += [v.points[sel], v.carve]
        parts['ids'] += [np.full(int(sel.sum()) + k, i, np.int32)]
        parts['hit'] += [~v.dynamic[sel], np.zeros(k, bool)]
        parts['bands'] += [v.band[sel], np.zeros(k, np.float32)]
        parts['cos'] += [v.cos[sel], np.ones(k, np.float32)]
        parts['labels'] += [v.labels[sel], np.full(k, 255, np.uint8)]
    return {k: np.concatenate(p) for k, p in parts.items()}


@pytest.mark.parametrize('carve_dynamic', [True, False])
def test_rays_built_view_by_view_are_the_concatenation(tmp_path, carve_dynamic):
    views = _views(tmp_path)
    assert sum(int(v.dynamic.sum()) for v in views) > 0 and sum(len(v.carve) for v in views) > 0
    ref = _concatenated(views, carve_dynamic)
    before = copy.deepcopy(views)
    rays = StaticRays.build(views, carve_dynamic)
    car = np.zeros(256, bool)
    car[ts.CAR] = True
    want_car = ref.pop('labels') == ts.CAR                 # the car is dynamic: its rays only where they carve
    assert want_car.any() == carve_dynamic
    np.testing.assert_array_equal(rays.end_of_class(views, car), want_car)  # cut rays: no class
    for key, want in ref.items():
        got = getattr(rays, key)
        assert got.dtype == want.dtype and np.array_equal(got, want), key
    for i, (v, b) in enumerate(zip(views, before)):       # the views keep their values
        assert np.array_equal(v.points, b.points) and np.array_equal(v.band, b.band)
        assert np.shares_memory(v.points, rays.ends) == carve_dynamic  # a segment, not a copy, when carving
        seg = slice(int(rays.start[i]), int(rays.start[i] + rays.n_pts[i]))
        assert np.array_equal(rays.ends[seg], b.points if carve_dynamic else b.points[~b.dynamic])
    assert rays.matches(views, carve_dynamic)
    assert len(StaticRays.build([], carve_dynamic).ends) == 0


def test_frame_stage_view_keeps_what_the_frame_stage_reads(tmp_path):
    views = _views(tmp_path)
    StaticRays.build(views, True)                          # the views as the static fusion leaves them
    for v in views:
        v.tracked = np.zeros(len(v.points), bool)
        v.tracked[np.flatnonzero(v.dynamic)[::3]] = True
    small = [v.frame_stage() for v in views]
    full = lattice_rays(views)
    for a, b in zip(full, lattice_rays(small)):
        assert np.array_equal(a, b)
    for v, s in zip(views, small):
        assert np.array_equal(v.points[v.dynamic], s.points[s.dynamic])
        assert np.array_equal(v.labels[v.dynamic], s.labels[s.dynamic])
        assert np.array_equal(v.tracked[v.dynamic], s.tracked[s.dynamic])
        assert s.cos is None and len(s.points) == int((v.dynamic | v.strided).sum()) < len(v.points)
        assert not np.shares_memory(s.points, v.points)    # arrays of its own: the scene's rays can go
        assert s.cam2img is v.cam2img and s.hw == v.hw
