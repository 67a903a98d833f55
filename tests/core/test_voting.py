import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID, FREE
from shelfocc.core.voting import class_histogram, vote, weight_vector

ROAD, CONE, CAR, WALL = (CLASS_TO_ID[n] for n in ('driveable_surface', 'traffic_cone', 'car', 'manmade'))


def test_plain_majority_on_hand_made_cloud():
    # voxel 0: 5 road, 2 cone; voxel 1: 1 car; voxel 2: empty; voxel 3: 3 wall 3 car (tie)
    flat = np.array([0] * 7 + [1] + [3] * 6)
    lab = np.array([ROAD] * 5 + [CONE] * 2 + [CAR] + [WALL] * 3 + [CAR] * 3)
    out = vote(class_histogram(flat, lab, 4))
    assert out.tolist() == [ROAD, CAR, FREE, CAR]  # tie with equal weights -> lower id (car=4 < 15)


def test_minority_priority_and_ties():
    flat = np.array([0] * 7 + [1] * 6)
    lab = np.array([ROAD] * 5 + [CONE] * 2 + [WALL] * 3 + [CAR] * 3)
    w = weight_vector({'traffic_cone': 3.0, 'manmade': 1.5})
    out = vote(class_histogram(flat, lab, 2), w)
    # 2 cones * 3 = 6 > 5 road; tie 3*1.5 wall vs 3*1 car -> wall wins on score
    assert out.tolist() == [CONE, WALL]
    # exact score tie: 2 cone*3 = 6 vs 6 road*1: the larger weight wins
    out = vote(class_histogram(np.zeros(8, int), np.array([ROAD] * 6 + [CONE] * 2), 1), w)
    assert out.tolist() == [CONE]


def test_min_points_and_brute_force():
    rng = np.random.default_rng(0)
    flat = rng.integers(0, 50, 2000)
    lab = rng.integers(0, 17, 2000)
    w = rng.uniform(0.5, 3, 17)
    out = vote(class_histogram(flat, lab, 50), w, min_points=45)
    for v in range(50):
        labs = lab[flat == v]
        if len(labs) < 45:
            assert out[v] == FREE
            continue
        scores = {c: np.sum(labs == c) * w[c] for c in set(labs.tolist())}
        best = max(scores.values())
        cands = [c for c, s in scores.items() if s == best]
        assert out[v] == sorted(cands, key=lambda c: (-w[c], c))[0]


def test_bad_input():
    with pytest.raises(ValueError):
        class_histogram(np.array([0]), np.array([17]), 1)
    with pytest.raises(ValueError):
        vote(np.zeros((3, 17), int), np.zeros(17))


def test_priority_rule_on_hand_made_cloud():
    ped = CLASS_TO_ID['pedestrian']
    # voxel 0: 8 road + 2 cone (20 %); voxel 1: 9 road + 1 cone (10 %); voxel 2: 6 wall, 2 ped, 2 cone
    flat = np.array([0] * 10 + [1] * 10 + [2] * 10)
    lab = np.array([ROAD] * 8 + [CONE] * 2 + [ROAD] * 9 + [CONE] + [WALL] * 6 + [ped] * 2 + [CONE] * 2)
    hist = class_histogram(flat, lab, 3)
    out = vote(hist, priority=[ped, CONE], min_share=0.2)
    assert out.tolist() == [CONE, ROAD, ped]      # share reached / not reached / first in priority order
    assert vote(hist, priority=[CONE, ped], min_share=0.2).tolist() == [CONE, ROAD, CONE]
    assert vote(hist).tolist() == [ROAD, ROAD, WALL]  # no priority: plain majority
    with pytest.raises(ValueError):
        vote(hist, priority=[17])
