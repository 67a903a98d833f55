"""robustness/motion_oracle: the annotation oracle of the motion split on hand-made keyframes (a parked car whose
box jitters, a car driving at 4 m/s), and the split's hook that takes its decisions."""
from collections import namedtuple

import numpy as np
import pytest

from shelfocc.core.grid import VoxelGrid
from shelfocc.robustness.motion_oracle import ParkedOracle, instance_tokens

from .test_parked_boxes import _keyframes

Frame = namedtuple('Frame', 'token timestamp')
GRID = VoxelGrid((0.0, -12.0, -3.2, 40.0, 12.0, 4.0), 0.4)


def _case():
    frames, truth = _keyframes()
    for k, f in enumerate(frames):
        f['timestamp'] = 1_000_000 + 500_000 * k
    rng = np.random.default_rng(1)

    def blob(centre, n=60):  # points within 0.6 m of a global centre, at car height
        return np.asarray(centre) + np.c_[rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(0.2, 1.4, n)]
    # instance 0: the parked car in keyframe 1; 1: the moving car in keyframe 2; 2: nothing annotated (keyframe 3);
    # 3: the parked car's place in keyframe 3, but two thirds of its points 3 m away from every box
    parts = [(blob(truth['parked'][0][1]), 1), (blob(truth['moving'][0][2]), 2), (blob((30.0, -8.0, 0.0)), 3),
             (np.r_[blob(truth['parked'][0][3], 20), blob((20.0, 9.5, 0.0), 40)], 3)]
    pts = np.concatenate([p for p, _ in parts])
    inst = np.concatenate([np.full(len(p), i) for i, (p, _) in enumerate(parts)])
    kf = np.concatenate([np.full(len(p), k) for p, k in parts])
    return frames, pts, inst, kf


def test_instance_tokens_by_the_box_that_holds_most_points():
    frames, pts, inst, kf = _case()
    assert instance_tokens(frames, kf, pts, inst, 5) == ['parked', 'moving', None, None, None]


def test_oracle_marks_the_parked_objects_from_voxel_centres():
    frames, pts, inst, kf = _case()
    idx, inside = GRID.points_to_indices(pts)
    assert inside.all()
    flat = GRID.flat_index(idx)
    flat[-1] = -1  # a point outside the scene grid counts for nothing
    engine_frames = [Frame(f'tok{k}', f['timestamp']) for k, f in enumerate(frames)]
    oracle = ParkedOracle(frames)
    assert oracle.parked == {'parked'}
    got = oracle(engine_frames, GRID, flat, inst, kf, 4)
    assert got.tolist() == [True, False, False, False]


def test_oracle_names_a_frame_of_no_keyframe():
    frames, pts, inst, kf = _case()
    stray = [Frame(f'tok{k}', f['timestamp'] + (7 if k == 2 else 0)) for k, f in enumerate(frames)]
    with pytest.raises(ValueError, match='tok2'):
        ParkedOracle(frames)(stray, GRID, np.zeros(len(pts), np.int64), inst, kf, 4)
