"""Tests of shelfocc.core.raycast against brute-force slab intersection and hand-made cases."""
import numpy as np
import pytest
from numba import njit

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast import (
    _INF,
    _clamp_index,
    _first_tmax,
    _passes_deep,
    _setup,
    _sign,
    camera_visibility,
    cast_first_hit,
    count_ray_traversals,
)
from shelfocc.core.raycast.shortcuts import CONE_FREE, CONE_HIDDEN, _cone_classes, _cone_columns, _pack_columns

UNIT = VoxelGrid((0, 0, 0, 6, 5, 4), 1.0)
ODD = VoxelGrid((-1.3, 0.2, -0.7, 2.2, 3.2, 1.8), 0.5)  # 7 x 6 x 5, not aligned with 0


# ----------------------------------------------------------------------------- brute force
def slab_intervals(o, d, grid, s_max):
    """Exact parameter interval ``[t0, t1]`` of ``o + s d``, ``0 <= s <= s_max``, inside every
    voxel box of ``grid`` (all voxels, vectorised). Returns ``(idx (V, 3), t0 (V,), t1 (V,))``."""
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing='ij'), -1).reshape(-1, 3)
    lo = grid.lower + idx * grid.voxel_size
    hi = lo + grid.voxel_size
    t0 = np.zeros(len(idx))
    t1 = np.full(len(idx), float(s_max))
    for a in range(3):
        if d[a] == 0:
            inside = (lo[:, a] <= o[a]) & (o[a] < hi[:, a])
            t1[~inside] = -1.0
            continue
        a0 = (lo[:, a] - o[a]) / d[a]
        a1 = (hi[:, a] - o[a]) / d[a]
        t0 = np.maximum(t0, np.minimum(a0, a1))
        t1 = np.minimum(t1, np.maximum(a0, a1))
    return idx, t0, t1


def crosses_cells(o, d, lo, cell, cells, t0, t1):
    """Whether ``o + s d``, ``t0 <= s <= t1``, crosses one of the boxes ``lo + c * cell`` (``c`` in
    ``cells``) over a positive length (slab intersection)."""
    for c in cells:
        b0 = lo + np.asarray(c) * cell
        a, z = t0, t1
        for ax in range(3):
            if d[ax] == 0:
                if not b0[ax] <= o[ax] < b0[ax] + cell:
                    a, z = 1.0, 0.0
                continue
            u0, u1 = (b0[ax] - o[ax]) / d[ax], (b0[ax] + cell - o[ax]) / d[ax]
            a, z = max(a, min(u0, u1)), min(z, max(u0, u1))
        if z - a > 1e-9:
            return True
    return False


def brute_counts(origins, ids, ends, grid, end_is_hit=None, band_abs=0.0, band_rel=0.0, ray_band=None,
                 cells=None, div=4):
    """Reference passes/hits: voxels the segment crosses over a positive length, minus the end
    voxel; a pass only if the voxel is left at ``s <= 1 - band / L``. ``cells``: optional dict
    voxel index -> sub-cells ``(cx, cy, cz)`` (``div`` per edge); such a voxel is passed only by
    segments crossing one of them."""
    passes = np.zeros(grid.shape, np.int64)
    hits = np.zeros(grid.shape, np.int64)
    for r in range(len(ends)):
        o = origins[ids[r]].astype(np.float64)
        e = ends[r].astype(np.float64)
        d = e - o
        length = np.linalg.norm(d)
        idx, t0, t1 = slab_intervals(o, d, grid, 1.0)
        crossed = t1 - t0 > 1e-9
        end_idx, end_in = grid.points_to_indices(e[None])
        keep = crossed & ~np.all(idx == end_idx[0], axis=1)
        band = band_abs + band_rel * length + (0.0 if ray_band is None else ray_band[r])
        if band > 0:
            keep &= t1 <= 1 - band / length
        if cells:
            for v in np.flatnonzero(keep):
                c = cells.get(tuple(int(i) for i in idx[v]))
                if c and not crosses_cells(o, d, grid.lower + idx[v] * grid.voxel_size, grid.voxel_size / div,
                                           c, t0[v], t1[v]):
                    keep[v] = False
        passes[tuple(idx[keep].T)] += 1
        if end_in[0] and (end_is_hit is None or end_is_hit[r]):
            hits[tuple(end_idx[0])] += 1
    return passes, hits


def brute_first_hit(occ, grid, o, d):
    d = d / np.linalg.norm(d)
    idx, t0, t1 = slab_intervals(o, d, grid, 1e9)
    crossed = t1 - t0 > 1e-9
    if not crossed.any():
        return -1, np.nan
    order = np.flatnonzero(crossed)[np.argsort(t0[crossed])]
    for v in order:
        if occ[tuple(idx[v])]:
            return grid.flat_index(idx[v][None])[0], t1[v]
    return -1, t1[crossed].max()


def random_points(rng, grid, n, margin):
    return rng.uniform(grid.lower - margin, grid.upper + margin, size=(n, 3))


# ----------------------------------------------------------------------------- count_ray_traversals
def count(origins, ends, grid, ids=None, **kw):
    origins = np.atleast_2d(np.asarray(origins, np.float64))
    ends = np.atleast_2d(np.asarray(ends, np.float32))
    ids = np.zeros(len(ends), np.int32) if ids is None else ids
    return count_ray_traversals(origins, ids, ends, grid, **kw)


def voxels(arr):
    """Sorted list of (index tuple, count) of the non-zero entries."""
    return [(tuple(int(v) for v in i), int(arr[tuple(i)])) for i in np.argwhere(arr)]


def test_smoke_shapes_dtypes():
    p, h = count([[0.5, 0.5, 0.5]], [[3.5, 0.5, 0.5]], UNIT)
    assert p.shape == h.shape == UNIT.shape and p.dtype == h.dtype == np.int32


@pytest.mark.parametrize('grid,margin', [(UNIT, 0.0), (UNIT, 2.5), (ODD, 1.3)])
def test_random_rays_match_brute_force(grid, margin):
    rng = np.random.default_rng(7)
    origins = random_points(rng, grid, 5, margin)
    ends = random_points(rng, grid, 400, margin).astype(np.float32)
    ids = rng.integers(0, 5, 400).astype(np.int32)
    p, h = count_ray_traversals(origins, ids, ends, grid)
    rp, rh = brute_counts(origins, ids, ends, grid)
    np.testing.assert_array_equal(p, rp)
    np.testing.assert_array_equal(h, rh)
    assert p.sum() > 0 and h.sum() > 0


def test_random_rays_band_and_end_is_hit_match_brute_force():
    rng = np.random.default_rng(11)
    origins = random_points(rng, ODD, 3, 1.0)
    ends = random_points(rng, ODD, 300, 1.0).astype(np.float32)
    ids = rng.integers(0, 3, 300)  # int64 ids are converted
    hit_mask = rng.random(300) < 0.6
    p, h = count_ray_traversals(origins, ids, ends, ODD, end_is_hit=hit_mask, band_abs=0.3, band_rel=0.1)
    rp, rh = brute_counts(origins, ids, ends, ODD, hit_mask, 0.3, 0.1)
    np.testing.assert_array_equal(p, rp)
    np.testing.assert_array_equal(h, rh)
    p0, _ = count_ray_traversals(origins, ids, ends, ODD, end_is_hit=hit_mask)
    assert p.sum() < p0.sum()  # the band removed passes
    ray_band = rng.uniform(0, 1.0, 300).astype(np.float32)
    p, h = count_ray_traversals(origins, ids, ends, ODD, end_is_hit=hit_mask, band_rel=0.05, ray_band=ray_band)
    rp, rh = brute_counts(origins, ids, ends, ODD, hit_mask, 0.0, 0.05, ray_band.astype(np.float64))
    np.testing.assert_array_equal(p, rp)
    np.testing.assert_array_equal(h, rh)


def cell_sets(points, grid, div, dilate):
    """Reference of ``fusion.subvoxel_masks`` as sets: voxel -> sub-cells within ``dilate`` of a point's."""
    out = {}
    for p in np.asarray(points, np.float64):
        q = (p - grid.lower) / grid.voxel_size
        v = np.floor(q).astype(int)
        if np.any(v < 0) or np.any(v >= grid.shape):
            continue
        c = np.minimum(np.floor((q - v) * div).astype(int), div - 1)
        cells = out.setdefault(tuple(int(i) for i in v), set())
        for off in np.ndindex(*(2 * dilate + 1,) * 3):
            n = c + np.asarray(off) - dilate
            if np.all((n >= 0) & (n < div)):
                cells.add(tuple(int(i) for i in n))
    return out


@pytest.mark.parametrize('div,dilate', [(4, 0), (4, 1), (2, 0), (3, 1)])
def test_subvoxel_masks_match_reference(div, dilate):
    from shelfocc.core.fusion import subvoxel_masks
    rng = np.random.default_rng(div * 10 + dilate)
    pts = random_points(rng, ODD, 300, 0.4).astype(np.float32)
    m = subvoxel_masks(pts, ODD, div, dilate)
    ref = cell_sets(pts.astype(np.float64), ODD, div, dilate)
    assert m.dtype == np.uint64 and m.shape == (ODD.num_voxels,)
    got = {}
    for f in np.flatnonzero(m):
        v = tuple(int(i) for i in np.unravel_index(f, ODD.shape))
        got[v] = {(b // (div * div), (b // div) % div, b % div) for b in range(div ** 3) if (int(m[f]) >> b) & 1}
    assert got == ref and len(ref) > 20
    with pytest.raises(ValueError, match='div'):
        subvoxel_masks(pts, ODD, 5)


@pytest.mark.parametrize('dilate', [0, 1])
def test_subvoxel_passes_match_brute_force(dilate):
    """A voxel with sub-cell evidence is passed only by rays crossing one of its marked sub-cells."""
    from shelfocc.core.fusion import subvoxel_masks
    rng = np.random.default_rng(3 + dilate)
    origins = random_points(rng, ODD, 4, 1.0)
    ends = random_points(rng, ODD, 300, 0.8).astype(np.float32)
    ids = rng.integers(0, 4, 300).astype(np.int32)
    marks = random_points(rng, ODD, 60, 0.0).astype(np.float32)   # a few points in some voxels
    sub = subvoxel_masks(marks, ODD, 4, dilate)
    p, h = count_ray_traversals(origins, ids, ends, ODD, sub_mask=sub, sub_div=4, band_abs=0.2)
    rp, rh = brute_counts(origins, ids, ends, ODD, band_abs=0.2, cells=cell_sets(marks, ODD, 4, dilate), div=4)
    np.testing.assert_array_equal(p, rp)
    np.testing.assert_array_equal(h, rh)
    p0, _ = count_ray_traversals(origins, ids, ends, ODD, band_abs=0.2)
    marked = sub.reshape(ODD.shape) != 0
    assert (p <= p0).all() and p[marked].sum() < p0[marked].sum()      # fewer passes where marked
    np.testing.assert_array_equal(p[~marked], p0[~marked])             # unchanged elsewhere


def test_sparse_masks_dropped_leave_the_filter_unchanged():
    """Masks of voxels holding fewer than min_points points are cleared (brute-force per-voxel count), and the
    confidence filter keeps the same points with the cleared masks as with all of them."""
    from shelfocc.core.classes import NUM_SEMANTIC
    from shelfocc.core.fusion import confirmed_points, flat_voxel_index, subvoxel_masks
    from shelfocc.core.subvoxel import drop_sparse_masks
    rng = np.random.default_rng(11)
    origins = random_points(rng, ODD, 4, 1.0)
    dense = np.repeat(random_points(rng, ODD, 25, 0.0), 6, axis=0) + rng.normal(0, 0.05, (150, 3))
    pts = np.concatenate([dense, random_points(rng, ODD, 120, 0.0)]).astype(np.float32)  # dense and lone voxels
    ids = rng.integers(0, 4, len(pts)).astype(np.int32)
    labels = rng.integers(0, 3, len(pts)).astype(np.uint8)
    flat = flat_voxel_index(pts, ODD)
    full = subvoxel_masks(pts, ODD, 4, 1)
    pruned = drop_sparse_masks(full.copy(), flat, 4)
    counts = {}
    for f in flat[flat >= 0]:
        counts[int(f)] = counts.get(int(f), 0) + 1
    ref = np.array([m if counts.get(f, 0) >= 4 else 0 for f, m in enumerate(full)], np.uint64)
    np.testing.assert_array_equal(pruned, ref)
    assert 0 < np.count_nonzero(pruned) < np.count_nonzero(full)
    ratio = np.ones(NUM_SEMANTIC)
    keeps = []
    for sub in (full, pruned):
        p, h = count_ray_traversals(origins, ids, pts, ODD, sub_mask=sub, sub_div=4, band_abs=0.1)
        keeps.append(confirmed_points(flat, labels, p, h, ratio, 4))
    np.testing.assert_array_equal(keeps[0], keeps[1])
    assert 0 < keeps[0].sum() < len(pts)
    np.testing.assert_array_equal(drop_sparse_masks(full.copy(), flat, 1), full)   # min_points 1: nothing pruned
    with pytest.raises(ValueError, match='voxels'):
        drop_sparse_masks(full[:10].copy(), flat, 4)
    # per-class floors (class 0: 1, class 1: 2, class 2: 4): a voxel's mask stays where it holds as many points as
    # the smallest floor of its points' classes, and the filter keeps the same points
    class_floor = np.full(NUM_SEMANTIC, 4)
    class_floor[:2] = (1, 2)
    pruned = drop_sparse_masks(full.copy(), flat, class_floor, labels)
    need = {}
    for f, c in zip(flat, labels):
        if f >= 0:
            need[int(f)] = min(need.get(int(f), 99), int(class_floor[c]))
    ref = np.array([m if counts.get(f, 0) >= need.get(f, 99) else 0 for f, m in enumerate(full)], np.uint64)
    np.testing.assert_array_equal(pruned, ref)
    assert np.count_nonzero(ref) < np.count_nonzero(full)
    keeps = [confirmed_points(flat, labels, *count_ray_traversals(origins, ids, pts, ODD, sub_mask=sub, sub_div=4,
                                                                  band_abs=0.1), ratio, class_floor)
             for sub in (full, pruned)]
    np.testing.assert_array_equal(keeps[0], keeps[1])
    with pytest.raises(ValueError, match='labels of the'):
        drop_sparse_masks(full.copy(), flat, class_floor, labels[:5])
    with pytest.raises(ValueError, match='no threshold'):
        drop_sparse_masks(full.copy(), flat, class_floor[:2], labels)


def test_subvoxel_pass_skimming_a_partly_filled_voxel():
    """Hand-made: points fill the bottom quarter of a voxel; a ray over them does not pass it, a ray
    through them does."""
    from shelfocc.core.fusion import subvoxel_masks
    pts = np.array([[2.1, 2.5, 1.05], [2.9, 2.5, 1.05], [2.5, 2.2, 1.1]], np.float32)  # voxel (2, 2, 1)
    sub = subvoxel_masks(pts, UNIT, 4, 0)
    over, _ = count([[0.5, 2.5, 1.8]], [[5.5, 2.5, 1.8]], UNIT, sub_mask=sub)
    through, _ = count([[0.5, 2.5, 1.1]], [[5.5, 2.5, 1.1]], UNIT, sub_mask=sub)
    plain, _ = count([[0.5, 2.5, 1.8]], [[5.5, 2.5, 1.8]], UNIT)
    assert plain[2, 2, 1] == 1 and over[2, 2, 1] == 0 and through[2, 2, 1] == 1
    assert over[1, 2, 1] == 1 and over[3, 2, 1] == 1                    # unmarked voxels count as before
    with pytest.raises(ValueError, match='sub_mask'):
        count([[0.5, 2.5, 1.8]], [[5.5, 2.5, 1.8]], UNIT, sub_mask=sub[:-1])


def test_threads_and_dtypes_agree():
    rng = np.random.default_rng(3)
    grid = VoxelGrid((0, 0, 0, 8, 8, 4), 0.5)
    origins = random_points(rng, grid, 4, 1.0)
    ends = random_points(rng, grid, 9000, 1.0).astype(np.float32)  # several work blocks
    ids = rng.integers(0, 4, 9000).astype(np.int32)
    p1, h1 = count_ray_traversals(origins, ids, ends, grid, num_threads=1)
    p2, h2 = count_ray_traversals(origins, ids, ends, grid, num_threads=2)
    p3, h3 = count_ray_traversals(origins, ids, ends.astype(np.float64), grid)
    for a, b in ((p1, p2), (h1, h2), (p1, p3), (h1, h3)):
        np.testing.assert_array_equal(a, b)
    assert h1.sum() == np.count_nonzero(grid.points_to_indices(ends)[1])


def test_kept_thread_counts_start_at_zero(monkeypatch):
    """The per-thread count buffer kept between calls (threads.thread_counts) is zeroed for every call: counts
    after a call on a bigger grid, on the same grid and from concurrent Python threads equal a one-thread call's."""
    import threading

    from shelfocc.core.raycast import threads
    from shelfocc.core.raycast.threads import release_scratch, thread_counts
    release_scratch()  # what earlier calls kept
    with thread_counts(1, 50) as buf:
        assert buf.shape == (1, 2, 50) and not buf.any()
        buf[:] = 7  # dirty it: the next holder must get zeros
    with thread_counts(1, 30) as buf:
        assert buf.shape == (1, 2, 30) and not buf.any()
    with thread_counts(1, 50) as a:
        with thread_counts(1, 50) as b:  # held: another buffer
            assert a is not b and not b.any()
            b[:] = 3
    with thread_counts(1, 50) as c:
        assert not c.any()
    with thread_counts(1, 50) as kept:
        kept[:] = 1
    monkeypatch.setattr(threads, 'SCRATCH_MAX_BYTES', 400)  # 50 voxels fit (400 B), 51 do not
    with thread_counts(1, 51) as big:  # larger than the kept one and than the cap: not kept
        assert big.shape == (1, 2, 51) and not big.any()
    assert threads._scratch.get('counts') is None
    monkeypatch.undo()
    release_scratch()
    rng = np.random.default_rng(5)
    big_grid, small_grid = VoxelGrid((0, 0, 0, 12, 10, 4), 0.5), VoxelGrid((0, 0, 0, 8, 8, 4), 0.5)
    rays = {}
    for g in (big_grid, small_grid):
        o = random_points(rng, g, 4, 1.0)
        e = random_points(rng, g, 9000, 1.0).astype(np.float32)
        rays[g] = (o, rng.integers(0, 4, 9000).astype(np.int32), e)
    ref = {g: count_ray_traversals(*rays[g], g, num_threads=1) for g in rays}
    for g in (big_grid, small_grid, small_grid, big_grid):
        for a, b in zip(count_ray_traversals(*rays[g], g, num_threads=2), ref[g]):
            np.testing.assert_array_equal(a, b)
    got = {}

    def run(g):
        got[g] = count_ray_traversals(*rays[g], g, num_threads=2)
    workers = [threading.Thread(target=run, args=(g,)) for g in rays]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    for g in rays:
        for a, b in zip(got[g], ref[g]):
            np.testing.assert_array_equal(a, b)


def _guarded_reference(origins, ids, ends, grid, band_abs=0.0):
    """Per-voxel passes and hits of the documented walk (walk.py: per-axis step counts, nearest boundary,
    ties to the higher axis), run step by step in Python for rays whose ends lie inside ``grid``; and the
    number of rays on which a walk without the step counts would step an axis once too often."""
    from shelfocc.core.raycast import walk
    passes, hits = np.zeros(grid.num_voxels, np.int64), np.zeros(grid.num_voxels, np.int64)
    nx, ny, nz = grid.shape
    oversteps = 0
    for oid, e in zip(ids, ends.astype(np.float64)):
        o = origins[oid]
        (ix, iy, iz), (jx, jy, jz) = (np.floor((p - grid.lower) / grid.voxel_size).astype(np.int64) for p in (o, e))
        d = e - o
        state = walk._walk_start.py_func(*o, *d, ix, iy, iz, jx, jy, jz, grid.lower, grid.voxel_size)
        stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = state
        f, mx, my, mz = walk._flat_start.py_func(ix, iy, iz, stx, sty, stz, ny, nz)
        length = float(np.sqrt(d @ d))
        s_lim = 1.0 - band_abs / length if band_abs > 0 and length > 0 else walk._INF
        # the unguarded walk: does it end elsewhere (an axis stepped too often)?
        g, ux, uy, uz = f, tx, ty, tz
        for _ in range(rx + ry + rz):
            if ux < uy and ux < uz:
                g, ux = g + mx, ux + dtx
            elif not ux < uy and uy < uz:
                g, uy = g + my, uy + dty
            else:
                g, uz = g + mz, uz + dtz
        oversteps += g != (jx * ny + jy) * nz + jz
        for _ in range(rx + ry + rz):
            ok, g, tx, ty, tz, rx, ry, rz = walk._step.py_func(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz,
                                                               s_lim)
            if not ok:
                break
            passes[f] += 1
            f = g
        hits[(jx * ny + jy) * nz + jz] += 1
    return passes.reshape(grid.shape), hits.reshape(grid.shape), oversteps


def lattice_rays(rng, n):
    """``(grid, origins, ids, ends, rng)``: 8 origins on half-voxels and ``n`` ends on voxel boundaries of a 0.4 m
    grid, where exact and near ties are everywhere."""
    grid = VoxelGrid((-8.0, -8.0, -1.2, 8.0, 8.0, 2.4), 0.4)
    origins = np.round(rng.uniform(grid.lower + 0.5, grid.upper - 0.5, (8, 3)) / 0.2) * 0.2
    ends = (np.round(rng.uniform(grid.lower + 0.2, grid.upper - 0.2, (n, 3)) / 0.4) * 0.4).astype(np.float32)
    return grid, origins, rng.integers(0, 8, n).astype(np.int32), ends, rng


@pytest.mark.parametrize('band_abs', [0.0, 0.3])
def test_lattice_rays_match_the_guarded_walk(band_abs):
    # origins and ends on voxel boundaries (0.4 m) and half-voxels: exact and near ties everywhere, where the kernel's
    # unguarded first walk (counting.py) oversteps and must be undone and walked again with the step counts
    grid, origins, ids, ends, _ = lattice_rays(np.random.default_rng(11), 3000)
    rp, rh, oversteps = _guarded_reference(origins, ids, ends, grid, band_abs)
    assert oversteps > 20  # the fallback is exercised
    for threads in (1, 2):
        p, h = count_ray_traversals(origins, ids, ends, grid, band_abs=band_abs, num_threads=threads)
        np.testing.assert_array_equal(p, rp)
        np.testing.assert_array_equal(h, rh)


@pytest.mark.parametrize('band_abs', [0.0, 0.3])
def test_lattice_rays_with_subvoxel_masks_match_the_guarded_walk(band_abs):
    # the sub-voxel test's unguarded first walk (counting._walk_free_sub) against the guarded walk with the test
    # (counting._walk_sub), ray by ray, on lattice rays whose ties make the first walk overstep and be undone
    from shelfocc.core.fusion import subvoxel_masks
    from shelfocc.core.raycast import counting, walk
    from shelfocc.core.subvoxel import box_masks
    grid, origins, ids, ends, rng = lattice_rays(np.random.default_rng(12), 2000)
    sub = subvoxel_masks(rng.uniform(grid.lower, grid.upper, (6000, 3)).astype(np.float32), grid, 4, 0)
    nx, ny, nz = grid.shape
    rp, rh = np.zeros(grid.num_voxels, np.int32), np.zeros(grid.num_voxels, np.int64)
    _, _, oversteps = _guarded_reference(origins, ids, ends, grid, band_abs)
    assert oversteps > 20  # the fallback is exercised
    for oid, e in zip(ids, ends.astype(np.float64)):
        o = origins[oid]
        (ix, iy, iz), (jx, jy, jz) = (np.floor((p - grid.lower) / grid.voxel_size).astype(np.int64) for p in (o, e))
        d = e - o
        stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = walk._walk_start(
            *o, *d, ix, iy, iz, jx, jy, jz, grid.lower, grid.voxel_size)
        f, mx, my, mz = walk._flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
        length = float(np.sqrt(d @ d))
        s_lim = 1.0 - band_abs / length if band_abs > 0 and length > 0 else walk._INF
        counting._walk_sub(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, ix, iy, iz, stx, sty, stz, s_lim,
                           *o, *d, grid.lower, grid.voxel_size, rp, sub, 4, box_masks(4))
        rh[(jx * ny + jy) * nz + jz] += 1
    for threads in (1, 2):
        p, h = count_ray_traversals(origins, ids, ends, grid, band_abs=band_abs, num_threads=threads, sub_mask=sub)
        np.testing.assert_array_equal(p.reshape(-1), rp)
        np.testing.assert_array_equal(h.reshape(-1), rh)
    assert (p != count_ray_traversals(origins, ids, ends, grid, band_abs=band_abs)[0]).any()  # the masks matter


def test_out_accumulates():
    rng = np.random.default_rng(4)
    origins = random_points(rng, ODD, 2, 0.5)
    ends = random_points(rng, ODD, 50, 0.5).astype(np.float32)
    ids = rng.integers(0, 2, 50).astype(np.int32)
    rp, rh = brute_counts(origins, ids, ends, ODD)
    out = (np.zeros(ODD.shape, np.int32), np.zeros(ODD.shape, np.int32))
    for sl in (slice(0, 20), slice(20, 50)):
        res = count_ray_traversals(origins, ids[sl], ends[sl], ODD, out=out)
    assert res[0] is out[0] and res[1] is out[1]
    np.testing.assert_array_equal(out[0], rp)
    np.testing.assert_array_equal(out[1], rh)
    with pytest.raises(ValueError, match='out'):
        count_ray_traversals(origins, ids, ends, ODD, out=(out[0], out[1].astype(np.int64)))


def test_axis_aligned_rays():
    p, h = count([[0.5, 1.5, 2.5]], [[4.5, 1.5, 2.5]], UNIT)
    assert voxels(p) == [((i, 1, 2), 1) for i in range(4)]
    assert voxels(h) == [((4, 1, 2), 1)]
    p, h = count([[2.5, 4.5, 3.5]], [[2.5, 4.5, 0.5]], UNIT)  # straight down
    assert voxels(p) == [((2, 4, k), 1) for k in (1, 2, 3)]
    assert voxels(h) == [((2, 4, 0), 1)]


def test_same_voxel_only_hits():
    p, h = count([[0.1, 0.1, 0.1]], [[0.9, 0.8, 0.7]], UNIT)
    assert p.sum() == 0 and voxels(h) == [((0, 0, 0), 1)]


def test_rays_on_voxel_boundaries_follow_floor():
    # along the plane y = 1 (a voxel boundary): floor puts the whole ray in row y = 1, both ways
    for o, e, passed, hit in [((0.5, 1.0, 0.5), (3.5, 1.0, 0.5), (0, 1, 2), 3),
                              ((3.5, 1.0, 0.5), (0.5, 1.0, 0.5), (3, 2, 1), 0)]:
        p, h = count([o], [e], UNIT)
        assert voxels(p) == sorted(((i, 1, 0), 1) for i in passed)
        assert voxels(h) == [((hit, 1, 0), 1)]
    # end exactly on a boundary: the end voxel is floor(end), from either side
    p, h = count([[0.5, 0.5, 0.5]], [[2.0, 0.5, 0.5]], UNIT)
    assert voxels(p) == [((0, 0, 0), 1), ((1, 0, 0), 1)] and voxels(h) == [((2, 0, 0), 1)]
    p, h = count([[3.5, 0.5, 0.5]], [[2.0, 0.5, 0.5]], UNIT)
    assert voxels(p) == [((3, 0, 0), 1)] and voxels(h) == [((2, 0, 0), 1)]
    # origin exactly on a boundary, moving down: its floor voxel still gets the pass
    p, h = count([[2.0, 0.5, 0.5]], [[0.5, 0.5, 0.5]], UNIT)
    assert voxels(p) == [((1, 0, 0), 1), ((2, 0, 0), 1)] and voxels(h) == [((0, 0, 0), 1)]


def test_ray_through_voxel_corners_is_deterministic():
    # through the edges at (1, 1) and (2, 2): a 4-connected path that steps y before x on ties
    p, h = count([[0.5, 0.5, 0.5]], [[2.5, 2.5, 0.5]], UNIT)
    assert voxels(p) == [((0, 0, 0), 1), ((0, 1, 0), 1), ((1, 1, 0), 1), ((1, 2, 0), 1)]
    assert voxels(h) == [((2, 2, 0), 1)]


def test_rays_starting_and_ending_outside():
    # origin outside, end inside: passes start at the entry voxel
    p, h = count([[-3.0, 0.5, 0.5]], [[2.5, 0.5, 0.5]], UNIT)
    assert voxels(p) == [((0, 0, 0), 1), ((1, 0, 0), 1)] and voxels(h) == [((2, 0, 0), 1)]
    # end outside: no hit, passes up to the exit voxel
    p, h = count([[3.5, 2.5, 1.5]], [[3.5, 2.5, 9.0]], UNIT)
    assert voxels(p) == [((3, 2, 1), 1), ((3, 2, 2), 1), ((3, 2, 3), 1)] and h.sum() == 0
    # both outside, crossing the grid
    p, h = count([[-1.0, 0.5, 3.5]], [[7.0, 0.5, 3.5]], UNIT)
    assert voxels(p) == [((i, 0, 3), 1) for i in range(6)] and h.sum() == 0
    # both outside, missing the grid; and an end exactly on the upper face (outside)
    p, h = count([[-1.0, -1.0, 0.5], [0.5, 0.5, 0.5]], [[7.0, -0.5, 0.5], [6.0, 0.5, 0.5]], UNIT,
                 ids=np.array([0, 1], np.int32))
    assert voxels(p) == [((i, 0, 0), 1) for i in range(6)] and h.sum() == 0


def test_segments_on_grid_faces_and_far_away():
    # in the lower face plane x = 0: inside (half-open voxels), counted in column x = 0
    p, h = count([[0.0, 0.5, 0.5]], [[0.0, 3.5, 0.5]], UNIT)
    assert voxels(p) == [((0, j, 0), 1) for j in range(3)] and voxels(h) == [((0, 3, 0), 1)]
    # in the upper face plane x = 6: outside, nothing is counted
    p, h = count([[6.0, 0.5, 0.5]], [[6.0, 3.5, 0.5]], UNIT)
    assert p.sum() == 0 and h.sum() == 0
    # touching the grid in a corner only
    p, h = count([[-1.0, 1.0, 0.5]], [[1.0, -1.0, 0.5]], UNIT)
    assert p.sum() == 0 and h.sum() == 0
    # an origin 100 km away
    p, h = count([[-1e5, 0.5, 0.5]], [[2.5, 0.5, 0.5]], UNIT)
    assert voxels(p) == [((0, 0, 0), 1), ((1, 0, 0), 1)] and voxels(h) == [((2, 0, 0), 1)]
    rng = np.random.default_rng(9)
    origins = rng.normal(size=(4, 3)) * 1e4
    ends = random_points(rng, ODD, 200, 0.5).astype(np.float32)
    ids = rng.integers(0, 4, 200).astype(np.int32)
    rp, rh = brute_counts(origins, ids, ends, ODD)
    p, h = count_ray_traversals(origins, ids, ends, ODD)
    np.testing.assert_array_equal(p, rp)
    np.testing.assert_array_equal(h, rh)


def test_band_on_grazing_ray_onto_ground():
    # camera 1.5 m up, end on the ground surface (z = 0.2, the middle of ground layer 0) 30 m away;
    # the ray dips into layer 0 at s = (1.5 - 0.4) / 1.3 of its length (25.4 m)
    grid = VoxelGrid((-0.4, -2.0, 0.0, 32.0, 2.0, 2.0), 0.4)
    o = np.array([0.0, 0.1, 1.5])
    e = np.array([30.0, 0.1, 0.2])
    length = np.linalg.norm(e - o)
    s_layer0 = (1.5 - 0.4) / 1.3
    p0, h0 = count([o], [e], grid)
    assert p0[:, :, 0].sum() > 8  # without a band the ground under the ray is carved
    p5, h5 = count([o], [e], grid, band_abs=length * (1 - s_layer0) + 1e-6)
    assert p5[:, :, 0].sum() == 0  # every layer-0 voxel is left within the band
    assert np.array_equal(h0, h5) and h5.sum() == 1
    np.testing.assert_array_equal(p5[:, :, 1:], p0[:, :, 1:] * (p5[:, :, 1:] > 0))
    rp, _ = brute_counts(o[None], [0], e[None].astype(np.float32), grid, band_abs=2.0, band_rel=0.05)
    np.testing.assert_array_equal(count([o], [e], grid, band_abs=2.0, band_rel=0.05)[0], rp)


def test_end_is_hit_false():
    o, e = [[0.5, 0.5, 0.5]], [[3.5, 2.5, 0.5], [3.5, 0.5, 0.5]]
    p_t, h_t = count(o, e, UNIT)
    p_f, h_f = count(o, e, UNIT, end_is_hit=np.array([False, True]))
    assert voxels(h_f) == [((3, 0, 0), 1)]
    assert h_t[3, 2, 0] == 1 and h_f[3, 2, 0] == 0 and p_f[3, 2, 0] == 0
    np.testing.assert_array_equal(p_t, p_f)


def test_bad_input():
    with pytest.raises(ValueError, match='origin_ids'):
        count_ray_traversals(np.zeros((1, 3)), np.array([1]), np.zeros((1, 3), np.float32), UNIT)
    with pytest.raises(ValueError, match='ends'):
        count_ray_traversals(np.zeros((1, 3)), np.array([0]), np.zeros((1, 2), np.float32), UNIT)
    with pytest.raises(ValueError, match='non-finite'):
        count_ray_traversals(np.zeros((1, 3)), np.array([0]), np.full((1, 3), np.nan, np.float32), UNIT)
    with pytest.raises(ValueError, match='band'):
        count_ray_traversals(np.zeros((1, 3)), np.array([0]), np.ones((1, 3), np.float32), UNIT, band_abs=-1)
    with pytest.raises(ValueError, match='ray_band'):
        count_ray_traversals(np.zeros((1, 3)), np.array([0]), np.ones((1, 3), np.float32), UNIT,
                             ray_band=np.array([np.nan]))


# ----------------------------------------------------------------------------- camera_visibility
def look_along_x(pos):
    """OpenCV camera at ``pos`` looking along +x (camera x = -y, camera y = -z)."""
    m = np.eye(4)
    m[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    m[:3, 3] = pos
    return m


K = np.array([[50.0, 0, 50], [0, 50, 40], [0, 0, 1]])  # 100 x 80 image, wide field of view
HW = np.array([[80, 100]])


def brute_visibility(occ, grid, cam2grid, k, hw):
    vis = np.zeros(grid.shape, bool)
    for c in range(len(cam2grid)):
        centre = cam2grid[c, :3, 3]
        cam_idx, cam_in = grid.points_to_indices(centre[None])
        world2cam = np.linalg.inv(cam2grid[c])
        for v in np.argwhere(~vis):
            target = grid.lower + (v + 0.5) * grid.voxel_size
            pc = world2cam[:3, :3] @ target + world2cam[:3, 3]
            if pc[2] <= 0:
                continue
            u, w = (k[c] @ pc)[:2] / pc[2]
            if not (0 <= u < hw[c, 1] and 0 <= w < hw[c, 0]):
                continue
            # targets: the centres of the faces turned to the camera (just inside), then the centre
            half = 0.5 * grid.voxel_size * (1 - 1e-6)
            targets = []
            for a in range(3):
                if abs(centre[a] - target[a]) > half:
                    t = target.copy()
                    t[a] += half if centre[a] > target[a] else -half
                    targets.append(t)
            for t in targets + [target]:
                idx, t0, t1 = slab_intervals(centre, t - centre, grid, 1.0)
                crossed = (t1 - t0 > 1e-9) & ~np.all(idx == v, axis=1)
                if cam_in[0]:
                    crossed &= ~np.all(idx == cam_idx[0], axis=1)
                if not occ[tuple(idx[crossed].T)].any():
                    vis[tuple(v)] = True
                    break
    return vis


# ----------------------------------------------------------------------------- previous visibility kernel
# The walk-every-segment camera_visibility kernel as of commit 5ae19aa, copied verbatim (docstrings
# dropped, names prefixed ref_) as the regression reference of the faster kernel, which must give
# bit-identical answers. It reuses the traversal helpers of shelfocc.core.raycast, unchanged since.

@njit(cache=True)
def ref_segment_blocked(occ, px, py, pz, i, j, k, ox, oy, oz, cam_inside, cx_, cy_, cz_, lower, vs, nx, ny, nz):
    dx = ox - px
    dy = oy - py
    dz = oz - pz
    if cam_inside:
        jx, jy, jz = cx_, cy_, cz_
    else:  # walk up to the voxel where the segment (seen from the target) leaves the grid
        _, _, _, _, s_exit = _setup(px, py, pz, dx, dy, dz, 1.0, lower, vs, nx, ny, nz)
        jx = _clamp_index(px + s_exit * dx, lower[0], vs, nx)
        jy = _clamp_index(py + s_exit * dy, lower[1], vs, ny)
        jz = _clamp_index(pz + s_exit * dz, lower[2], vs, nz)
    ix, iy, iz = np.int64(i), np.int64(j), np.int64(k)
    stx = _sign(jx - ix)
    sty = _sign(jy - iy)
    stz = _sign(jz - iz)
    tx, dtx = _first_tmax(px, dx, ix, stx, lower[0], vs)
    ty, dty = _first_tmax(py, dy, iy, sty, lower[1], vs)
    tz, dtz = _first_tmax(pz, dz, iz, stz, lower[2], vs)
    rx = abs(jx - ix)
    ry = abs(jy - iy)
    rz = abs(jz - iz)
    n = rx + ry + rz
    last = n - 1 if cam_inside else n  # the camera's own voxel is not checked
    for _step in range(last):
        if tx < ty:
            if tx < tz:
                ix += stx
                rx -= 1
                tx = tx + dtx if rx > 0 else _INF
                if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
                    return True
                continue
        elif ty < tz:
            iy += sty
            ry -= 1
            ty = ty + dty if ry > 0 else _INF
            if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
                return True
            continue
        iz += stz
        rz -= 1
        tz = tz + dtz if rz > 0 else _INF
        if occ[np.uint64(ix), np.uint64(iy), np.uint64(iz)]:
            return True
    return False


@njit(cache=True)
def ref_visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                         max_range, out):
    nx, ny, nz = occ.shape
    n_cams = grid2cam.shape[0]
    cx = lower[0] + (i + 0.5) * vs
    for j in range(ny):
        cy = lower[1] + (j + 0.5) * vs
        for k in range(nz):
            cz = lower[2] + (k + 0.5) * vs
            for c in range(n_cams):
                m = grid2cam[c]
                px = m[0, 0] * cx + m[0, 1] * cy + m[0, 2] * cz + m[0, 3]
                py = m[1, 0] * cx + m[1, 1] * cy + m[1, 2] * cz + m[1, 3]
                pz = m[2, 0] * cx + m[2, 1] * cy + m[2, 2] * cz + m[2, 3]
                if not pz > 0.0:
                    continue
                kk = cam2img[c]
                u = (kk[0, 0] * px + kk[0, 1] * py + kk[0, 2] * pz) / pz
                v = (kk[1, 0] * px + kk[1, 1] * py + kk[1, 2] * pz) / pz
                if not (u >= 0.0 and u < image_hw[c, 1] and v >= 0.0 and v < image_hw[c, 0]):
                    continue
                if max_range > 0.0 and px * px + py * py + pz * pz > max_range * max_range:
                    continue
                if ref_voxel_seen(occ, cam_centres[c, 0], cam_centres[c, 1], cam_centres[c, 2], cam_in[c],
                                  cam_vox[c, 0], cam_vox[c, 1], cam_vox[c, 2], cx, cy, cz, i, j, k, lower,
                                  vs, nx, ny, nz):
                    out[i, j, k] = True
                    break


@njit(cache=True)
def ref_voxel_seen(occ, ox, oy, oz, cam_inside, cix, ciy, ciz, cx, cy, cz, i, j, k, lower, vs, nx, ny, nz):
    h = 0.5 * vs * (1.0 - 1e-6)
    for a in range(3):
        fx, fy, fz = cx, cy, cz
        if a == 0:
            if abs(ox - cx) <= h:
                continue
            fx = cx + h if ox > cx else cx - h
        elif a == 1:
            if abs(oy - cy) <= h:
                continue
            fy = cy + h if oy > cy else cy - h
        else:
            if abs(oz - cz) <= h:
                continue
            fz = cz + h if oz > cz else cz - h
        if not ref_segment_blocked(occ, fx, fy, fz, i, j, k, ox, oy, oz, cam_inside, cix, ciy, ciz,
                                   lower, vs, nx, ny, nz):
            return True
    return not ref_segment_blocked(occ, cx, cy, cz, i, j, k, ox, oy, oz, cam_inside, cix, ciy, ciz,
                                   lower, vs, nx, ny, nz)


@njit(cache=True)
def ref_visibility_kernel(occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw, max_range,
                          out):
    for i in range(occ.shape[0]):
        ref_visibility_slice(i, occ, lower, vs, grid2cam, cam_centres, cam_vox, cam_in, cam2img, image_hw,
                             max_range, out)


def ref_visibility(occ, grid, cam2grid, ks, hw, max_range=None):
    """The previous kernel, set up as camera_visibility does."""
    grid2cam = np.stack([np.linalg.inv(m) for m in cam2grid])
    centres = np.ascontiguousarray(cam2grid[:, :3, 3])
    cam_vox, cam_in = grid.points_to_indices(centres)
    cam_vox = np.ascontiguousarray(np.where(cam_in[:, None], cam_vox, 0))
    out = np.zeros(grid.shape, bool)
    ref_visibility_kernel(np.ascontiguousarray(occ), grid.lower, grid.voxel_size, grid2cam, centres, cam_vox, cam_in,
                          np.ascontiguousarray(ks, dtype=np.float64), hw.astype(np.float64),
                          -1.0 if max_range is None else float(max_range), out)
    return out


def test_grazing_ground_surface_is_visible():
    # a flat floor seen from 1.6 m: the segment to each floor voxel's centre runs through the floor
    # voxels before it, the one to its top face does not, so the whole floor in view is visible
    grid = VoxelGrid((0, -4, 0, 20, 4, 3.2), 0.4)
    occ = np.zeros(grid.shape, bool)
    occ[:, :, 0] = True
    vis = camera_visibility(occ, grid, look_along_x([0.1, 0.1, 1.6])[None], K[None], HW)
    centres = grid.centers()[:, :, 0]
    u_ok = np.abs(centres[..., 1] - 0.1) < 0.95 * (centres[..., 0] - 0.1)  # inside the 90 degree fov
    in_view = (centres[..., 0] > 2.0) & u_ok
    assert vis[:, :, 0][in_view].all()
    assert not vis[:, :, 1:][occ[:, :, 1:]].any()


def test_wall_hides_what_is_behind():
    grid = VoxelGrid((0, -4, -2, 10, 4, 2), 1.0)
    occ = np.zeros(grid.shape, bool)
    occ[6] = True  # a full wall at x index 6
    vis = camera_visibility(occ, grid, look_along_x([0.3, 0.1, 0.2])[None], K[None], HW)
    assert vis[6].any() and not vis[7:].any()   # the first occupied layer is visible, behind it not
    assert vis[3, 4, 2] and vis[6, 4, 2]        # straight ahead
    # voxels whose centres project outside the image (steep angles near the camera) are not visible
    assert not vis[0].any() and not vis[1, 0, 0]


def test_visibility_outside_every_frustum_and_range():
    grid = VoxelGrid((-5, -5, -1, 5, 5, 1), 1.0)
    occ = np.zeros(grid.shape, bool)
    vis = camera_visibility(occ, grid, look_along_x([0.2, 0.3, 0.1])[None], K[None], HW)
    assert not vis[:5].any() and vis[6:, 5, 1].all()  # behind the camera: never visible
    vis_r = camera_visibility(occ, grid, look_along_x([0.2, 0.3, 0.1])[None], K[None], HW, max_range=2.5)
    centres = grid.centers() - np.array([0.2, 0.3, 0.1])
    assert not vis_r[np.linalg.norm(centres, axis=-1) > 2.5].any() and vis_r.sum() > 0


def test_camera_own_voxel_is_skipped():
    grid = VoxelGrid((0, -2, -1, 6, 2, 1), 1.0)
    occ = np.zeros(grid.shape, bool)
    occ[0, 2, 1] = True  # the camera's own voxel
    vis = camera_visibility(occ, grid, look_along_x([0.6, 0.4, 0.3])[None], K[None], HW)
    assert vis[3:, 2, 1].all()


@pytest.mark.parametrize('outside', [False, True])
def test_random_visibility_matches_brute_force(outside):
    rng = np.random.default_rng(5)
    grid = VoxelGrid((0, -3, -1, 8, 3, 2), 1.0)
    occ = rng.random(grid.shape) < 0.15
    cams = [look_along_x([-2.37, 0.31, 0.13] if outside else [0.37, 0.31, 0.13])]
    turn = look_along_x([7.63, -0.29, 0.41])
    turn[:3, :3] = np.diag([-1, -1, 1]) @ turn[:3, :3]  # looking along -x
    cams.append(turn)
    cams = np.stack(cams)
    ks = np.stack([K, K * [[0.5], [0.5], [1]]])
    hw = np.array([[80, 100], [40, 50]])
    vis = camera_visibility(occ, grid, cams, ks, hw)
    np.testing.assert_array_equal(vis, brute_visibility(occ, grid, cams, ks, hw))
    assert 0 < vis.sum() < vis.size
    ks4 = np.tile(np.eye(4), (2, 1, 1))
    ks4[:, :3, :3] = ks
    np.testing.assert_array_equal(camera_visibility(occ, grid, cams, ks4, hw), vis)  # 4x4 cam2img
    np.testing.assert_array_equal(camera_visibility(occ, grid, cams, ks, hw, num_threads=1), vis)


def street_scene(rng, grid, n_boxes):
    """Ground layer at z index 1, boxes standing on it, sparse clutter (poles, leaves) above."""
    occ = np.zeros(grid.shape, bool)
    occ[:, :, 1] = True
    nx, ny, nz = grid.shape
    for _ in range(n_boxes):
        x, y = rng.integers(0, nx - 2), rng.integers(0, ny - 2)
        sx, sy, sz = rng.integers(1, max(nx // 6, 2)), rng.integers(1, max(ny // 6, 2)), rng.integers(1, nz - 1)
        occ[x:x + sx, y:y + sy, 2:2 + sz] = True
    occ |= rng.random(grid.shape) < 0.01
    return occ


def yawed(pos, yaw_deg):
    """OpenCV camera at ``pos`` looking along ego yaw ``yaw_deg``, level."""
    m = look_along_x(pos)
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    m[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ m[:3, :3]
    return m


@pytest.mark.parametrize('aligned', [False, True])
def test_visibility_matches_previous_kernel(aligned):
    # a street-like grid big enough for long hidden and free stretches; 'aligned' puts the cameras on
    # voxel corners and edges, where the walks meet exact ties
    rng = np.random.default_rng(11 + aligned)
    grid = VoxelGrid((-12.0, -10.0, -0.8, 12.0, 10.0, 4.0), 0.4)  # 60 x 50 x 12
    occ = street_scene(rng, grid, 40)
    ctr = [0.0, 0.0, 1.2] if aligned else [0.13, -0.27, 1.37]
    occ[tuple(grid.points_to_indices(np.array([ctr]))[0][0])] = True  # the cameras' voxel is occupied
    cams = np.stack([yawed(np.add(ctr, [0.0, 0.0, 0.0]), yaw) for yaw in (0, 60, 120, 180, 240, 300)]
                    + [yawed([-14.0 if aligned else -14.13, 0.4 if aligned else 0.51, 2.0], 0)])  # outside
    ks = np.stack([K] * 7)
    hw = np.array([[80, 100]] * 7)
    vis = camera_visibility(occ, grid, cams, ks, hw, num_threads=2)
    np.testing.assert_array_equal(vis, ref_visibility(occ, grid, cams, ks, hw))
    assert 0.05 < vis.mean() < 0.95 and (vis & occ).any() and (~vis & ~occ).any()
    np.testing.assert_array_equal(camera_visibility(occ, grid, cams, ks, hw, num_threads=1), vis)
    vis_r = camera_visibility(occ, grid, cams, ks, hw, max_range=6.0)
    np.testing.assert_array_equal(vis_r, ref_visibility(occ, grid, cams, ks, hw, max_range=6.0))


def test_scene_visibility_matches_brute_force():
    # walls and boxes hide whole regions: most hidden voxels are decided by occluders met before
    rng = np.random.default_rng(3)
    grid = VoxelGrid((0, -4, -1, 12, 4, 3), 1.0)  # 12 x 8 x 4
    occ = street_scene(rng, grid, 6)
    occ[7, 1:6, 2:4] = True  # a wall
    cams = np.stack([look_along_x([0.41, 0.23, 0.62]), yawed([0.41, 0.23, 0.62], 35)])
    ks = np.stack([K, K])
    hw = np.array([[80, 100], [80, 100]])
    vis = camera_visibility(occ, grid, cams, ks, hw)
    np.testing.assert_array_equal(vis, brute_visibility(occ, grid, cams, ks, hw))
    assert 0 < vis.sum() < vis.size and not vis[8:, 2:5, 2:4].any()


def test_passes_deep_means_the_segment_crosses_the_voxel():
    # the shortcut's premise: a segment reported to run deep through voxel w crosses w over a
    # positive length (so the walk visits it), checked against the exact slab intervals
    rng = np.random.default_rng(8)
    grid = ODD
    n_true = 0
    for _ in range(400):
        p, o = random_points(rng, grid, 2, 0.3)
        w = rng.integers(0, grid.shape)
        d = o - p
        iv = [1.0 / v if v != 0 else _INF for v in d]
        deep = _passes_deep(p[0], p[1], p[2], iv[0], iv[1], iv[2], w[0], w[1], w[2], grid.lower, grid.voxel_size)
        idx, t0, t1 = slab_intervals(p, d, grid, 1.0)
        sel = np.all(idx == w, axis=1)
        crossed = (t1 - t0)[sel][0] * np.linalg.norm(d)
        if deep:
            n_true += 1
            assert crossed > 1e-7
        elif crossed > 1e-3:
            raise AssertionError(f'segment crossing {crossed} m of voxel {w} not reported deep')
    axis = np.array([grid.lower[0] - 1.0, grid.lower[1] + 0.75, grid.lower[2] + 0.25])  # along x, inside row 1, 0
    end = axis + [10.0, 0, 0]
    iv = (1.0 / (end - axis)[0], _INF, _INF)
    assert _passes_deep(*axis, *iv, 3, 1, 0, grid.lower, grid.voxel_size)
    assert not _passes_deep(*axis, *iv, 3, 2, 0, grid.lower, grid.voxel_size)
    assert n_true > 5


def _cone_by_columns(occ, cix, ciy, ciz, out):
    bits = np.zeros(occ.shape[:2], np.uint64)
    _pack_columns(occ, bits)
    _cone_columns(bits, occ.shape[2], cix, ciy, ciz, np.zeros_like(bits), np.zeros_like(bits), out)


@pytest.mark.parametrize('cone_fn', [_cone_classes, _cone_by_columns], ids=['per_voxel', 'columns'])
def test_cone_classes_decide_every_segment_to_the_camera(cone_fn):
    # from every point of a voxel marked free (hidden), every segment to a point of the camera's voxel is
    # free (blocked) by the reference walk; a box of free voxels around the camera is marked free; the
    # voxels behind a wall are hidden, and under a ground layer seen from above
    rng = np.random.default_rng(4)
    grid = VoxelGrid((0, 0, 0, 9, 7, 5), 1.0)
    lower, vs = grid.lower, grid.voxel_size
    nx, ny, nz = grid.shape
    n_marked = np.zeros(3, int)
    for trial in range(40):
        occ = rng.random(grid.shape) < (0.12 if trial < 20 else 0.4)
        c = rng.integers(0, occ.shape)
        at_c = (np.indices(occ.shape).transpose(1, 2, 3, 0) == c).all(-1)
        lo = np.maximum(c - rng.integers(0, 3, 3), 0)
        hi = np.minimum(c + rng.integers(0, 3, 3), np.array(occ.shape) - 1)
        box = np.zeros(occ.shape, bool)
        box[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1, lo[2]:hi[2] + 1] = True
        occ &= ~box
        occ[tuple(c)] = trial % 2 == 0  # the camera's own voxel may be occupied
        cone = np.zeros(occ.shape, np.uint8)
        cone_fn(occ, *c, cone)
        assert cone[tuple(c)] == CONE_FREE and (cone[box] == CONE_FREE).all()
        assert not ((cone == CONE_FREE) & occ & ~at_c).any()
        for w in np.argwhere(cone > 0):
            n_marked[cone[tuple(w)]] += 1
            for _ in range(3):
                p = lower + (w + rng.random(3)) * vs
                o = lower + (c + rng.random(3)) * vs
                blocked = ref_segment_blocked(occ, *p, *w, *o, True, *c, lower, vs, nx, ny, nz)
                assert blocked == (cone[tuple(w)] == CONE_HIDDEN), (trial, w)
    assert n_marked[CONE_FREE] > 300 and n_marked[CONE_HIDDEN] > 300
    occ = np.zeros(grid.shape, bool)
    occ[5, :, :] = True  # a wall across x
    occ[:, :, 1] = True  # and a ground layer
    cone = np.zeros(occ.shape, np.uint8)
    cone_fn(occ, 1, 3, 3, cone)
    assert (cone[:5, :, 2:] == CONE_FREE).all() and (cone[6:] == CONE_HIDDEN).all()
    assert (cone[:, :, 0] == CONE_HIDDEN).all() and (cone[5, :, 2:] == 0).all()


@pytest.mark.parametrize('nz', [1, 2, 16, 33, 63, 64])
def test_cone_columns_equal_the_per_voxel_rule(nz):
    # every layer count a column packs (1 .. 64), cameras in the bottom, top and middle layers and at the
    # grid's edges, sparse to dense occupancy, an occupied camera voxel
    rng = np.random.default_rng(nz)
    for trial in range(12):
        shape = (int(rng.integers(1, 12)), int(rng.integers(1, 12)), nz)
        occ = rng.random(shape) < (0.05, 0.2, 0.5)[trial % 3]
        c = [int(rng.integers(0, n)) for n in shape]
        c[2] = (0, nz - 1, nz // 2, c[2])[trial % 4]
        occ[tuple(c)] = trial % 2 == 0
        want, got = np.zeros(shape, np.uint8), np.zeros(shape, np.uint8)
        _cone_classes(occ, *c, want)
        _cone_by_columns(occ, *c, got)
        np.testing.assert_array_equal(got, want, err_msg=f'{shape} camera {c}')


# ----------------------------------------------------------------------------- cast_first_hit
def test_first_hit_closed_forms():
    grid = VoxelGrid((0, 0, 0, 10, 10, 4), 1.0)
    occ = np.zeros(grid.shape, bool)
    occ[7, 2, 1] = True
    occ[3, 3, 0] = True
    origins = np.array([[0.3, 2.5, 1.5],     # along +x onto (7, 2, 1): exits it at x = 8
                        [-4.0, 2.5, 1.5],    # same from outside the grid
                        [0.5, 0.5, 0.5],     # 45 degrees through voxel corners onto (3, 3, 0)
                        [5.5, 5.5, 1.2],     # straight up, no hit: leaves at z = 4
                        [5.5, 5.5, 1.2],     # (2, 1, 0) direction, no hit: leaves at x = 10
                        [20.0, 20.0, 20.0]])  # misses the grid
    dirs = np.array([[1.0, 0, 0], [2.0, 0, 0], [1, 1, 0], [0, 0, 1], [2, 1, 0], [1, 0, 0]])
    hit, dist = cast_first_hit(occ, grid, origins, dirs)
    flat = lambda *i: grid.flat_index(np.array([i]))[0]  # noqa: E731
    np.testing.assert_array_equal(hit, [flat(7, 2, 1), flat(7, 2, 1), flat(3, 3, 0), -1, -1, -1])
    expected = [7.7, 12.0, 3.5 * np.sqrt(2), 2.8, 4.5 * np.sqrt(5) / 2]
    np.testing.assert_allclose(dist[:5], expected, rtol=1e-12)
    assert np.isnan(dist[5])


def test_first_hit_random_matches_brute_force():
    rng = np.random.default_rng(2)
    occ = rng.random(ODD.shape) < 0.15
    origins = random_points(rng, ODD, 200, 1.5)
    dirs = rng.normal(size=(200, 3))
    hit, dist = cast_first_hit(occ, ODD, origins, dirs)
    ref = [brute_first_hit(occ, ODD, o, d) for o, d in zip(origins, dirs)]
    np.testing.assert_array_equal(hit, [r[0] for r in ref])
    np.testing.assert_allclose(dist, [r[1] for r in ref], rtol=1e-9, atol=1e-9)
    assert (hit >= 0).sum() > 20 and (hit < 0).sum() > 20
    many = np.repeat(origins, 30, axis=0), np.repeat(dirs, 30, axis=0)  # several blocks of rays
    h1, d1 = cast_first_hit(occ, ODD, *many, num_threads=1)
    h2, d2 = cast_first_hit(occ, ODD, *many, num_threads=2)
    np.testing.assert_array_equal(h1, np.repeat(hit, 30))
    np.testing.assert_array_equal(h2, h1)
    np.testing.assert_array_equal(d2, d1)


def test_first_hit_bad_input():
    occ = np.zeros(UNIT.shape, bool)
    with pytest.raises(ValueError, match='zero-length'):
        cast_first_hit(occ, UNIT, np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match='grid shape'):
        cast_first_hit(occ[:2], UNIT, np.zeros((1, 3)), np.ones((1, 3)))


def test_subvoxel_masks_accumulate_over_parts():
    """Masks built part by part into one ``out`` are the masks of all the points at once."""
    from shelfocc.core.fusion import subvoxel_masks
    pts = random_points(np.random.default_rng(11), ODD, 400, 0.4).astype(np.float32)
    out = np.zeros(ODD.num_voxels, np.uint64)
    for part in np.array_split(pts, 5):
        assert subvoxel_masks(part, ODD, 4, 1, out=out) is out
    assert np.array_equal(out, subvoxel_masks(pts, ODD, 4, 1))
    with pytest.raises(ValueError, match='out must be'):
        subvoxel_masks(pts, ODD, 4, 1, out=np.zeros(ODD.num_voxels, np.int64))


@pytest.mark.parametrize('sub', [False, True])
def test_count_ray_traversals_dispatch_is_direct(monkeypatch, sub):
    """A warm call goes straight to the compiled kernel: numba's compile path (``_compile_for_args``, entered
    when no compiled signature matches the call, as a ``literally`` argument makes every call do) is not
    entered again for the same argument types (the label run calls it once per frame and once per scene)."""
    from numba.core.dispatcher import Dispatcher
    rng = np.random.default_rng(3)
    ends = rng.uniform(0, 4, (50, 3)).astype(np.float32)
    kw = dict(sub_mask=np.zeros(UNIT.num_voxels, np.uint64)) if sub else {}
    count_ray_traversals(np.array([[0.5, 0.5, 0.5]]), np.zeros(50, np.int32), ends, UNIT, **kw)  # warm
    entered = []
    original = Dispatcher._compile_for_args

    def counting(self, *args, **kws):
        entered.append(self.py_func.__name__)
        return original(self, *args, **kws)

    monkeypatch.setattr(Dispatcher, '_compile_for_args', counting)
    for _ in range(2):
        count_ray_traversals(np.array([[0.5, 0.5, 0.5]]), np.zeros(50, np.int32), ends, UNIT, **kw)
    assert entered == []
