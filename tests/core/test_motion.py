"""core/motion.py: connected components against a breadth-first search, and the multi-frame evidence of
instances on hand-made counts (closed-form scores)."""
from collections import deque

import numpy as np
import pytest

from shelfocc.core.motion import (
    InstanceEvidence,
    frame_votes,
    instance_evidence,
    stationary_instances,
    voxel_components,
)


def _bfs_components(keys, shape):
    """Reference: breadth-first search over the 26-neighbourhood of each voxel, on index triples."""
    cells = {tuple(int(v) for v in np.unravel_index(k, shape)): i for i, k in enumerate(keys)}
    comp = -np.ones(len(keys), int)
    n = 0
    for start, i0 in cells.items():
        if comp[i0] >= 0:
            continue
        comp[i0] = n
        todo = deque([start])
        while todo:
            x, y, z = todo.popleft()
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        j = cells.get((x + dx, y + dy, z + dz))
                        if j is not None and comp[j] < 0:
                            comp[j] = n
                            todo.append((x + dx, y + dy, z + dz))
        n += 1
    return comp


@pytest.mark.parametrize('seed,fill', [(0, 0.05), (1, 0.15), (2, 0.3)])
def test_components_match_bfs(seed, fill):
    shape = (12, 9, 5)
    rng = np.random.default_rng(seed)
    keys = np.flatnonzero(rng.random(np.prod(shape)) < fill).astype(np.int64)
    got = voxel_components(keys, shape)
    ref = _bfs_components(keys, shape)
    # the same partition (component ids may differ by a permutation)
    pairs = set(zip(got.tolist(), ref.tolist()))
    assert len(pairs) == len(set(got.tolist())) == len(set(ref.tolist()))


def test_components_hand_made():
    shape = (6, 6, 6)
    # a diagonal chain (corner neighbours), an isolated voxel, and a voxel at the grid's far edge whose
    # flat index is next to the chain's but which is not its neighbour
    chain = [(0, 0, 0), (1, 1, 1), (2, 2, 2)]
    lone = [(5, 0, 0)]
    edge = [(0, 0, 5)]
    keys = np.sort(np.ravel_multi_index(tuple(np.array(chain + lone + edge).T), shape))
    comp = voxel_components(keys, shape)
    idx = {k: c for k, c in zip(keys.tolist(), comp.tolist())}
    c = [idx[int(np.ravel_multi_index(v, shape))] for v in chain + lone + edge]
    assert c[0] == c[1] == c[2]
    assert len({c[0], c[3], c[4]}) == 3
    with pytest.raises(ValueError):
        voxel_components(np.array([3, 1]), shape)


def test_evidence_closed_form():
    """Two instances of frame 0 in a 10-voxel grid, frames 0.5 s apart, ``min_gap`` 1 s.

    * A (voxels 1, 2; class 4): frame 2 (1 s away) hits voxel 1 twice and voxel 2 once with class 4; frame 1
      (0.5 s, too near) hits voxel 2 five times; frame 3 hits voxel 1 with class 7 (another group). Passes:
      voxel 1 once, voxel 2 none. Per point r: voxel 1 -> 2 / 3, voxel 2 -> 1; A has one point in each.
    * B (voxel 5; class 4): only frame 1 hits it; 3 passes. r = 0.
    """
    rows = []  # (voxel, instance, frame, class)
    rows += [(1, 0, 0, 4), (2, 0, 0, 4)]
    rows += [(5, 1, 0, 4)]
    rows += [(1, 2, 2, 4), (1, 2, 2, 4), (2, 2, 2, 4)]
    rows += [(2, 3, 1, 4)] * 5 + [(5, 3, 1, 4)]
    rows += [(1, 4, 3, 7)]
    a = np.array(rows)
    passes = np.zeros(10, np.int32)
    passes[1], passes[5] = 1, 3
    ev = instance_evidence(a[:, 0], a[:, 1], a[:, 2], np.ones(len(a), bool), passes, 5, labels=a[:, 3],
                           frame_times=np.array([0.0, 0.5, 1.0, 1.5]), min_gap=1.0)
    assert ev.score[0] == pytest.approx((2 / 3 + 1) / 2)
    assert ev.score[1] == pytest.approx(0.0)
    assert ev.evidence[0] == 1.0 and ev.evidence[1] == 1.0
    assert ev.other_frames[0] == 1          # frame 2 only (frame 1 too near, frame 3 another class)
    assert ev.other_frames[1] == 0
    assert ev.points.tolist() == [2, 1, 3, 6, 1]
    # without the time gap frame 1's hits count: B gets 1 / (1 + 3)
    ev0 = instance_evidence(a[:, 0], a[:, 1], a[:, 2], np.ones(len(a), bool), passes, 5, labels=a[:, 3],
                            frame_times=np.array([0.0, 0.5, 1.0, 1.5]), min_gap=0.0)
    assert ev0.score[1] == pytest.approx(0.25)
    # without classes frame 3's class-7 hit confirms voxel 1 too: r = 3 / 4 there
    ev1 = instance_evidence(a[:, 0], a[:, 1], a[:, 2], np.ones(len(a), bool), passes, 5,
                            frame_times=np.array([0.0, 0.5, 1.0, 1.5]), min_gap=1.0)
    assert ev1.score[0] == pytest.approx((3 / 4 + 1) / 2)


def test_evidence_lattice_and_outside():
    """Hits count only on the ray lattice (``strided``); points outside the grid count for nothing."""
    flat = np.array([3, 3, 3, -1])
    inst = np.array([0, 1, 1, 0])
    frame = np.array([0, 2, 2, 0])
    strided = np.array([True, True, False, True])
    ev = instance_evidence(flat, inst, frame, strided, np.zeros(5, np.int32), 2, min_gap=1.0)
    assert ev.score[0] == pytest.approx(1.0)   # one lattice hit of frame 2, no pass
    assert ev.evidence[0] == pytest.approx(0.5)  # its second point is outside the grid
    assert ev.points[0] == 2


def test_decision():
    ev = InstanceEvidence(score=np.array([0.9, 0.9, 0.9, 0.1, np.nan]), evidence=np.array([1, 0.2, 1, 1, 0.]),
                          other_frames=np.array([5, 5, 1, 5, 0]), points=np.ones(5, int))
    assert stationary_instances(ev, 0.2, 0.5, 2).tolist() == [True, False, False, False, False]


def _votes_reference(flat, inst, frame, strided, labels, frame_passes, voxels, n_inst, times, min_gap, min_share):
    """Brute force of frame_votes: per instance and allowed frame, the hits and passes summed over its points;
    the frame votes where its evidence covers min_share of the instance's points."""
    score, others, evidence = np.full(n_inst, np.nan), np.zeros(n_inst, int), np.zeros(n_inst)
    for i in range(n_inst):
        pts = np.flatnonzero((inst == i) & (flat >= 0))
        f = frame[pts[0]]
        ratios, seen = [], np.zeros(len(pts), bool)
        for g in range(frame_passes.shape[1]):
            if abs(times[g] - times[f]) < min_gap:
                continue
            h = p = 0.0
            covered = 0
            for j, n in enumerate(pts):
                hn = sum(1 for m in range(len(flat)) if frame[m] == g and flat[m] == flat[n] and labels[m] == labels[n]
                         and strided[m])
                pn = frame_passes[list(voxels).index(flat[n]), g]
                h, p = h + hn, p + pn
                seen[j] |= hn + pn > 0
                covered += hn + pn > 0
            if h + p > 0 and covered >= min_share * np.sum(inst == i):
                ratios.append(h / (h + p))
            others[i] += h > 0
        score[i] = np.median(ratios) if ratios else np.nan
        evidence[i] = seen.sum() / np.sum(inst == i)
    return score, others, evidence


@pytest.mark.parametrize('min_share', [0.0, 0.9])
def test_frame_votes_match_brute_force(min_share):
    rng = np.random.default_rng(5)
    n, n_f, n_inst = 300, 6, 12
    frame = rng.integers(0, n_f, n)
    inst = (frame * 2 + rng.integers(0, 2, n)).astype(np.int64)  # two instances per frame
    flat = rng.integers(0, 25, n).astype(np.int64)
    flat[rng.random(n) < 0.05] = -1
    strided, labels = rng.random(n) < 0.7, rng.integers(0, 2, n)
    voxels = np.arange(25, dtype=np.int64)
    passes = rng.integers(0, 3, (25, n_f)) * (rng.random((25, n_f)) < 0.3)
    times = np.arange(n_f) * 0.5
    ev = frame_votes(flat, inst, frame, strided, passes, voxels, n_inst, labels=labels, frame_times=times, min_gap=1.0,
                     min_share=min_share)
    score, others, evidence = _votes_reference(flat, inst, frame, strided, labels, passes, voxels, n_inst, times, 1.0,
                                               min_share)
    if min_share:  # the share drops some votes: some scores differ from those of every frame voting
        ev0 = frame_votes(flat, inst, frame, strided, passes, voxels, n_inst, labels=labels, frame_times=times,
                          min_gap=1.0)
        assert not np.allclose(ev.score, ev0.score, equal_nan=True)
    np.testing.assert_allclose(ev.score, score, equal_nan=True)
    np.testing.assert_array_equal(ev.other_frames, others)
    np.testing.assert_allclose(ev.evidence, evidence)
    with pytest.raises(ValueError, match='voxels'):
        frame_votes(flat, inst, frame, strided, passes[:, :5], voxels, n_inst, frame_times=times)
    with pytest.raises(ValueError, match='every voxel'):
        frame_votes(flat, inst, frame, strided, passes[1:], voxels[1:], n_inst, frame_times=times)


def test_frame_votes_tell_a_slow_long_mover_from_a_parked_object():
    """Hand-made: a 10-voxel object seen in 8 frames 1 s apart, 5 hits per voxel; every frame passes once
    through each voxel of the track the object does not fill at its time. Moving by 6 voxels a frame, the
    frames before and after still cover 4 of its voxels each: pooled, a middle frame's object scores
    (8 * 5 / 11 + 2 * 0) / 10 = 0.36 and looks stationary (> 0.2); by vote, 2 of its 7 other frames see it
    occupied and the median is 0. Parked, every frame hits it: 1 either way."""
    n_f, length, step = 8, 10, 6
    times = np.arange(n_f, dtype=np.float64)

    def scene(moving):
        flat, frame = [], []
        for f in range(n_f):
            start = f * step if moving else 0
            for v in range(start, start + length):
                flat += [v] * 5
                frame += [f] * 5
        flat, frame = np.array(flat, np.int64), np.array(frame, np.int64)
        voxels = np.unique(flat)
        passes = np.ones((len(voxels), n_f), np.int64)
        for f in range(n_f):
            passes[np.isin(voxels, flat[frame == f]), f] = 0
        return flat, frame, passes, voxels

    for moving in (True, False):
        flat, frame, passes, voxels = scene(moving)
        strided = np.ones(len(flat), bool)
        votes = frame_votes(flat, frame, frame, strided, passes, voxels, n_f, frame_times=times, min_gap=1.0)
        pooled_passes = np.zeros(int(voxels.max()) + 1, np.int64)
        pooled_passes[voxels] = passes.sum(axis=1)
        pooled = instance_evidence(flat, frame, frame, strided, pooled_passes, n_f, frame_times=times, min_gap=1.0)
        if moving:
            mid = slice(1, n_f - 1)
            np.testing.assert_allclose(pooled.score[mid], (8 * 5 / 11) / 10)
            assert np.all(votes.score[mid] == 0.0) and np.all(votes.other_frames[mid] == 2), votes
        else:
            assert np.all(votes.score == 1.0) and np.all(pooled.score == 1.0)
            assert np.all(votes.other_frames == n_f - 1)
