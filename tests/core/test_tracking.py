"""core/tracking.py: assignment against brute force, association on hand-made tracks (crossing paths, an
occlusion gap, a merged mask) and registration against known rigid motions."""
import itertools

import numpy as np
import pytest

from shelfocc.core.tracking import Detection, assign, associate, icp, kabsch


def _brute(cost):
    """Reference: the most finite pairs, then the least total cost, over every injective assignment."""
    r, c = cost.shape
    best = (-1, np.inf)
    small, big = (r, c) if r <= c else (c, r)
    for perm in itertools.permutations(range(big), small):
        pairs = [(i, j) for i, j in enumerate(perm)] if r <= c else [(j, i) for i, j in enumerate(perm)]
        fin = [(i, j) for i, j in pairs if np.isfinite(cost[i, j])]
        key = (len(fin), -sum(cost[i, j] for i, j in fin))
        if key > (best[0], -best[1]):
            best = (len(fin), sum(cost[i, j] for i, j in fin))
    return best


@pytest.mark.parametrize('shape,seed', [((4, 4), 0), ((3, 5), 1), ((5, 3), 2), ((5, 5), 3), ((1, 4), 4)])
def test_assign_matches_brute_force(shape, seed):
    rng = np.random.default_rng(seed)
    cost = rng.random(shape) * 10
    cost[rng.random(shape) < 0.3] = np.inf
    rows, cols = assign(cost)
    assert len(set(rows.tolist())) == len(rows) and len(set(cols.tolist())) == len(cols)
    assert np.isfinite(cost[rows, cols]).all()
    n, total = _brute(cost)
    assert len(rows) == n
    assert cost[rows, cols].sum() == pytest.approx(total)


def _frames(objects, times, drop=(), merge=None):
    """Detections of objects ``[(p0, velocity, group)]`` at ``times``; ``drop``: (frame, object) pairs not
    seen; ``merge``: (frame, a, b) -> one detection at the midpoint of a and b. Detections shuffled per frame.
    Returns (frames, truth) with truth[f][k] the object of detection k (a merge: -1)."""
    rng = np.random.default_rng(0)
    frames, truth = [], []
    for f, t in enumerate(times):
        dets, tr = [], []
        for o, (p0, vel, g) in enumerate(objects):
            if (f, o) in drop or (merge and merge[0] == f and o in merge[1:]):
                continue
            dets.append(Detection(t, np.asarray(p0, float) + np.asarray(vel, float) * t, g))
            tr.append(o)
        if merge and merge[0] == f:
            a, b = merge[1:]
            pa = np.asarray(objects[a][0], float) + np.asarray(objects[a][1], float) * t
            pb = np.asarray(objects[b][0], float) + np.asarray(objects[b][1], float) * t
            dets.append(Detection(t, (pa + pb) / 2, objects[a][2]))
            tr.append(-1)
        order = rng.permutation(len(dets))
        frames.append([dets[i] for i in order])
        truth.append([tr[i] for i in order])
    return frames, truth


def _consistent(ids, truth):
    """Every true object keeps one track id and no two objects share one (merged detections ignored)."""
    seen = {}
    for fid, ftr in zip(ids, truth):
        for i, o in zip(fid, ftr):
            if o >= 0:
                seen.setdefault(o, set()).add(i)
    per_obj = [next(iter(s)) for s in seen.values() if len(s) == 1]
    return len(per_obj) == len(seen) and len(set(per_obj)) == len(per_obj)


def test_crossing_paths():
    """Two cars on crossing lines (8 m/s, 0.5 s frames) pass within a metre of each other: constant-velocity
    prediction keeps each on its own track where nearest-centroid matching would swap them."""
    objects = [((-20.0, -0.5, 0.0), (8.0, 0.0, 0.0), 0), ((0.0, -20.0, 0.0), (0.0, 8.0, 0.0), 0)]
    frames, truth = _frames(objects, np.arange(10) * 0.5)
    assert _consistent(associate(frames), truth)


def test_occlusion_gap_bridged_and_too_long_gap_not():
    objects = [((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), 0), ((0.0, 6.0, 0.0), (-4.0, 0.0, 0.0), 2)]
    times = np.arange(10) * 0.5
    frames, truth = _frames(objects, times, drop={(4, 0), (5, 0)})      # 1.5 s unseen: bridged
    assert _consistent(associate(frames, max_gap=1.5), truth)
    frames, truth = _frames(objects, times, drop={(3, 0), (4, 0), (5, 0), (6, 0)})  # 2.5 s: a new track
    ids = associate(frames, max_gap=1.5)
    obj0 = {i for fid, ftr in zip(ids, truth) for i, o in zip(fid, ftr) if o == 0}
    assert len(obj0) == 2


def test_merged_mask_does_not_swap_the_tracks():
    """Two pedestrians walking side by side are one mask in frame 4: one track takes it, the other coasts,
    and both continue with their own ids after."""
    objects = [((0.0, 0.0, 0.0), (1.4, 0.0, 0.0), 1), ((0.0, 0.8, 0.0), (1.4, 0.0, 0.0), 1)]
    frames, truth = _frames(objects, np.arange(10) * 0.5, merge=(4, 0, 1))
    ids = associate(frames, gate_abs=0.6, gate_rel=0.5)
    assert _consistent(ids, truth)


def test_groups_are_not_associated():
    objects = [((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0), ((0.1, 0.0, 0.0), (1.0, 0.0, 0.0), 1)]
    frames, truth = _frames(objects, np.arange(4) * 0.5)
    assert _consistent(associate(frames), truth)


def _rigid(yaw, t):
    m = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = t
    return m


def test_kabsch_recovers_a_known_motion():
    rng = np.random.default_rng(1)
    pts = rng.random((200, 3)) * [4.5, 1.8, 1.5]
    truth = _rigid(0.4, [3.0, -2.0, 0.1])
    moved = pts @ truth[:3, :3].T + truth[:3, 3]
    np.testing.assert_allclose(kabsch(pts, moved, yaw_only=True), truth, atol=1e-9)
    np.testing.assert_allclose(kabsch(pts, moved), truth, atol=1e-9)


def test_icp_converges_from_a_perturbed_start():
    """A car-sized box surface moved by 0.3 rad and 2 m; ICP from the centroid shift alone (no rotation)
    recovers the motion to a few centimetres despite 1 cm noise and a different sampling of the target."""
    rng = np.random.default_rng(2)

    size = np.array([4.5, 1.8, 1.5])

    def box_surface(n):
        p = rng.random((n, 3)) * size
        face = rng.integers(0, 3, n)                       # one coordinate snapped to one of its two faces
        p[np.arange(n), face] = np.where(rng.random(n) < 0.5, 0.0, size[face])
        return p
    src = box_surface(1500)
    truth = _rigid(0.3, [2.0, 1.0, 0.0])
    dst = box_surface(1500) @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.01, (1500, 3))
    init = np.eye(4)
    init[:3, 3] = dst.mean(0) - src.mean(0)
    res = icp(src, dst, init=init, max_dist=1.5, iterations=60)
    assert res.converged
    moved = src @ res.transform[:3, :3].T + res.transform[:3, 3]
    ref = src @ truth[:3, :3].T + truth[:3, 3]
    assert np.abs(moved - ref).max() < 0.1


@pytest.mark.parametrize('table', [True, False])
def test_grid_nearest_matches_brute_force(table, monkeypatch):
    """The ICP's neighbour search (a grid of radius-sized cells, with the table of the cells' first points or
    the binary search of a grid too large for one) against all pairs: the same nearest point within the
    radius, and none beyond it."""
    from shelfocc.core import tracking
    from shelfocc.core.tracking import _nearest
    if not table:
        monkeypatch.setattr(tracking, '_MAX_TABLE_CELLS', 0)
    rng = np.random.default_rng(5)
    src, dst = rng.random((400, 3)) * [6, 3, 2] - 1, rng.random((300, 3)) * [4, 2, 1.5]
    idx, dist = _nearest(src, dst, 0.3)
    d = np.linalg.norm(src[:, None] - dst[None], axis=-1)
    near = d.min(1) <= 0.3
    assert near.any() and (~near).any()
    np.testing.assert_array_equal(idx[near], d.argmin(1)[near])
    np.testing.assert_allclose(dist[near], d.min(1)[near])
    assert (idx[~near] == -1).all() and np.isinf(dist[~near]).all()



def test_icp_refuses_an_empty_target():
    with pytest.raises(ValueError, match='dst has no points'):
        icp(np.zeros((5, 3)), np.zeros((0, 3)))
