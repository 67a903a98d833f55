"""Tests of the sub-voxel chord test of shelfocc.core.subvoxel against brute-force slab intersection."""
import numpy as np
import pytest

from shelfocc.core.subvoxel import box_masks, chord_crosses_marks

VS = 0.4


def voxel_interval(o, d, b, vs):
    """Exact parameter interval ``[t0, t1]`` of ``o + t d`` inside the box ``[b, b + vs]`` (empty: t0 >= t1)."""
    t0, t1 = -np.inf, np.inf
    for a in range(3):
        if d[a] == 0:
            if not b[a] <= o[a] < b[a] + vs:
                return 1.0, 0.0
            continue
        u, w = (b[a] - o[a]) / d[a], (b[a] + vs - o[a]) / d[a]
        t0, t1 = max(t0, min(u, w)), min(t1, max(u, w))
    return t0, t1


def brute_crosses(m, b, o, d, t0, t1, vs, div):
    """Reference: the chord ``[t0, t1]`` crosses a marked sub-cell over a positive length (one slab test per
    sub-cell of the bits ``(cx * div + cy) * div + cz`` of ``m``)."""
    h = vs / div
    for bit in range(div ** 3):
        if not (int(m) >> bit) & 1:
            continue
        c = np.array([bit // (div * div), (bit // div) % div, bit % div])
        a, z = voxel_interval(o, d, b + c * h, h)
        if min(z, t1) - max(a, t0) > 1e-12:
            return True
    return False


def call(m, b, o, d, t0, t1, div=4):
    return bool(chord_crosses_marks(np.uint64(m), float(b[0]), float(b[1]), float(b[2]), float(o[0]), float(o[1]),
                                    float(o[2]), float(d[0]), float(d[1]), float(d[2]), float(t0), float(t1), VS, div,
                                    box_masks(div)))


def bit(c, div=4):
    return 1 << ((c[0] * div + c[1]) * div + c[2])


@pytest.mark.parametrize('div', [2, 3, 4])
def test_random_chords_match_brute_force(div):
    rng = np.random.default_rng(div)
    b = np.array([1.2, -0.8, 0.4])
    n_true = n = 0
    while n < 3000:
        o = b + rng.uniform(-1.5, 1.9, 3)
        d = b + rng.uniform(0, VS, 3) - o           # through a random point of the voxel
        if rng.random() < 0.2:                       # some chords parallel to a face
            d[rng.integers(3)] = 0.0
        t0, t1 = voxel_interval(o, d, b, VS)
        t0, t1 = max(t0, 0.0), min(t1, 1.0)
        if not t1 - t0 > 1e-9:
            continue
        m = 0
        for _ in range(rng.integers(1, 6)):          # a few marks
            m |= 1 << int(rng.integers(div ** 3))
        ref = brute_crosses(m, b, o, d, t0, t1, VS, div)
        assert call(m, b, o, d, t0, t1, div) == ref, (m, o, d, t0, t1)
        n += 1
        n_true += ref
    assert 0.1 * n < n_true < 0.9 * n                # both outcomes are exercised


def test_two_by_two_corner_cut():
    """Hand-made: a chord in the z = const plane crossing the 2 x 2 cells (0, 0), (1, 1) and (1, 0) of a
    voxel (its box holds 4 cells): a mark in the fourth cell (0, 1), the one it misses, is not crossed."""
    b = np.zeros(3)
    h = VS / 4
    o = np.array([-h * 0.5, h * 0.2, 0.05])          # enters at y ~ 0.46 h, ends inside at (1.8 h, 1.4 h)
    e = np.array([1.8 * h, 1.4 * h, 0.05])
    d = e - o
    t0, t1 = voxel_interval(o, d, b, VS)
    t0, t1 = max(t0, 0.0), min(t1, 1.0)
    # cells (cx, cy) of the chord inside the voxel: (0, 0) -> (1, 0) -> (1, 1): it crosses y = h at x > h
    y_at_h = o[1] + (h - o[0]) / d[0] * d[1]
    assert y_at_h < h
    miss, cross = bit((0, 1, 0)), bit((1, 0, 0))
    assert not call(miss, b, o, d, t0, t1) and not brute_crosses(miss, b, o, d, t0, t1, VS, 4)
    assert call(cross, b, o, d, t0, t1) and brute_crosses(cross, b, o, d, t0, t1, VS, 4)
    assert call(bit((0, 0, 0)), b, o, d, t0, t1) and call(bit((1, 1, 0)), b, o, d, t0, t1)  # entry, last cell
    assert not call(bit((0, 0, 3)) | bit((3, 3, 0)), b, o, d, t0, t1)                         # outside its box


def test_axis_parallel_chord_crosses_a_line_of_cells():
    """A chord along x at fixed (y, z) crosses the 4 cells of its row and no other."""
    b = np.zeros(3)
    h = VS / 4
    o = np.array([-1.0, 2.5 * h, 0.5 * h])
    d = np.array([2.0, 0.0, 0.0])
    t0, t1 = voxel_interval(o, d, b, VS)
    for cx in range(4):
        assert call(bit((cx, 2, 0)), b, o, d, t0, t1)
        assert not call(bit((cx, 1, 0)) | bit((cx, 2, 1)), b, o, d, t0, t1)
    # a part of the chord only: cells 1 and 2 along x
    s0, s1 = (h * 1.2 - o[0]) / d[0], (h * 2.7 - o[0]) / d[0]
    assert call(bit((1, 2, 0)), b, o, d, s0, s1) and call(bit((2, 2, 0)), b, o, d, s0, s1)
    assert not call(bit((0, 2, 0)) | bit((3, 2, 0)), b, o, d, s0, s1)
