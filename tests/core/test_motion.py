"""core/motion.py: connected components against a breadth-first search, and the multi-frame evidence of
instances on hand-made counts (closed-form scores)."""
from collections import deque

import numpy as np
import pytest

from shelfocc.core.motion import InstanceEvidence, instance_evidence, stationary_instances, voxel_components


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
