"""core/objects.py: headings against closed forms, registration against a known rigid motion, the consensus
filter against counts by hand, pose interpolation, and free-space clipping on a hand-made camera."""
import numpy as np
import pytest

from shelfocc.core.objects import (
    consensus_model,
    depth_images,
    interpolate_pose,
    pose_yaw,
    register_track,
    seen_through,
    track_yaws,
    transform,
    yaw_pose,
)
from shelfocc.core.tracking import Detection, associate

SIZE = np.array([4.5, 1.8, 1.5])


def test_track_yaws_straight_circle_and_standing():
    t = np.arange(8) * 0.5
    head = 2.5
    line = np.stack([np.cos(head) * 6 * t, np.sin(head) * 6 * t, np.zeros_like(t)], 1)
    np.testing.assert_allclose(track_yaws(t, line, min_speed=1.0), head, atol=1e-9)
    # a circle of radius 20 m at 0.25 rad/s: the heading is the tangent, phase + pi/2 (within the fit's chord error)
    phase = 0.25 * t
    circle = np.stack([20 * np.cos(phase), 20 * np.sin(phase), np.zeros_like(t)], 1)
    yaw = track_yaws(t, circle, min_speed=1.0, window=1)
    err = (yaw - (phase + np.pi / 2) + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(err[1:-1]).max() < 1e-6       # symmetric window: the chord is parallel to the tangent
    assert np.abs(err).max() < 0.07              # one-sided at the ends: off by half the turn of one step
    standing = np.random.default_rng(0).normal(0, 0.05, (8, 3))
    np.testing.assert_array_equal(track_yaws(t, standing, min_speed=1.0), 0.0)


def _box_surface(rng, n, sides=(0, 1, 2, 3, 4)):
    """``n`` points on the faces of a car-sized box at the origin: 0 -x, 1 +x, 2 -y, 3 +y, 4 top."""
    p = rng.random((n, 3)) * SIZE - SIZE / 2
    face = rng.choice(sides, n)
    axis = np.array([0, 0, 1, 1, 2])[face]
    val = np.where(face % 2 == 0, -SIZE[axis] / 2, SIZE[axis] / 2)
    val[face == 4] = SIZE[2] / 2
    p[np.arange(n), axis] = val
    return p


def _moving_track(rng, k=6, sides_of=None):
    """A car driving a gentle curve; each frame sees 2-3 faces. Returns (points, true poses, times)."""
    times = np.arange(k) * 0.5
    truth = [yaw_pose(0.05 * i, [8.0 * t, 0.4 * t ** 2, 0.75]) for i, t in enumerate(times)]
    pts = []
    for i, g in enumerate(truth):
        sides = sides_of(i) if sides_of else ((0, 2, 4) if i < k // 2 else (1, 2, 4))
        pts.append(transform(g, _box_surface(rng, 1200, sides)) + rng.normal(0, 0.02, (1200, 3)))
    return pts, truth, times


def test_register_track_recovers_a_known_rigid_motion():
    """A car seen from behind in the first frames and from the front in the last (its side and roof always):
    the initial poses from the partial views' centroids are off by up to half the car (and the headings by
    up to 0.1 rad); the registered poses agree with the truth, up to one common object-frame offset, within
    one Occ3D voxel (0.4 m) on every point of the car, where the initial ones are metres off."""
    rng = np.random.default_rng(3)
    pts, truth, _ = _moving_track(rng)
    init = [yaw_pose(pose_yaw(g) + rng.uniform(-0.1, 0.1), p.mean(0)) for g, p in zip(truth, pts)]
    reg = register_track(pts, init, voxel=0.2, max_dist=0.8, min_inliers=0.5, max_shift=2.0)
    assert reg.ok.all()
    r = reg.reference
    body = _box_surface(rng, 500)

    def err(poses, k):
        rel, rel_true = poses[k] @ np.linalg.inv(poses[r]), truth[k] @ np.linalg.inv(truth[r])
        return np.abs(transform(rel, transform(truth[r], body)) - transform(rel_true, transform(truth[r], body))).max()
    assert max(err(init, k) for k in range(len(pts))) > 1.0
    assert max(err(reg.object2global, k) for k in range(len(pts))) < 0.4


def test_register_track_refuses_a_wrong_observation():
    """An observation that is another object 3 m beside the track (a wrong association) does not register."""
    rng = np.random.default_rng(4)
    pts, truth, _ = _moving_track(rng)
    pts[2] = pts[2] + [0.0, 3.0, 0.0]
    init = [yaw_pose(pose_yaw(g), g[:3, 3]) for g in truth]
    init[2] = yaw_pose(pose_yaw(truth[2]), truth[2][:3, 3])       # its pose where the track predicts it
    reg = register_track(pts, init, voxel=0.2, max_dist=0.8, min_inliers=0.5, max_shift=2.0)
    assert not reg.ok[2] and reg.ok[[0, 1, 3, 4, 5]].all()
    assert np.isinf(reg.rmse[2])


def test_consensus_model_against_counts_by_hand():
    """Voxel (0, 0, 0) of 0.5 m is hit by all 3 observations (2 points each): kept, every 3rd of its 6 points;
    voxel (2, 0, 0) by observation 0 alone (10 points): dropped at min_support 2, kept (all 10) at 1."""
    a = np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]])
    lone = np.full((10, 3), 0.1) + [1.0, 0, 0]
    obs = [np.concatenate([a, lone]), a + 0.05, a + 0.1]
    labs = [np.full(len(o), 4, np.uint8) for o in obs]
    p, lab, kept, total = consensus_model(obs, labs, voxel=0.5, min_support=2)
    assert (kept, total) == (1, 2) and len(p) == 2 and (np.floor(p / 0.5) == 0).all()
    p1, _, kept1, _ = consensus_model(obs, labs, voxel=0.5, min_support=1)
    assert kept1 == 2 and len(p1) == 2 + 10
    assert consensus_model(obs, labs, voxel=0.5, min_support=4)[0].shape == (0, 3)


def test_interpolate_pose_midpoint_and_yaw_wrap():
    poses = [yaw_pose(np.deg2rad(170), [0, 0, 0]), yaw_pose(np.deg2rad(-170), [2, 4, 0])]
    mid = interpolate_pose(0.5, np.array([0.0, 1.0]), poses)
    assert abs(abs(pose_yaw(mid)) - np.pi) < 1e-9                   # through 180 degrees, not through 0
    np.testing.assert_allclose(mid[:3, 3], [1, 2, 0])
    np.testing.assert_allclose(interpolate_pose(1.0, np.array([0.0, 1.0]), poses), poses[1])
    with pytest.raises(ValueError, match='outside the track span'):
        interpolate_pose(1.5, np.array([0.0, 1.0]), poses)


def test_interpolate_pose_extrapolates_at_constant_velocity():
    """Up to ``extrapolate`` s past either end, along the end segment: 2 m/s in x and 10 deg/s of yaw."""
    times = np.array([0.0, 1.0, 2.0])
    poses = [yaw_pose(np.deg2rad(10 * t), [2 * t, 1, 0]) for t in times]
    for t in (-0.05, 2.05):
        p = interpolate_pose(t, times, poses, extrapolate=0.1)
        np.testing.assert_allclose(p[:3, 3], [2 * t, 1, 0], atol=1e-12)
        assert abs(pose_yaw(p) - np.deg2rad(10 * t)) < 1e-12
    with pytest.raises(ValueError, match='outside the track span'):
        interpolate_pose(2.2, times, poses, extrapolate=0.1)


def test_seen_through_on_a_hand_made_camera():
    """A camera at the origin looking along +z (OpenCV) at a wall at z = 10 over the right half of its image;
    the left half has no depth (sky). Band 0.4 + 0.04 * range."""
    k = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    u, v = np.meshgrid(np.arange(50, 100) + 0.5, np.arange(80) + 0.5)
    ends = np.stack([(u - 50) / 100 * 10, (v - 40) / 100 * 10, np.full_like(u, 10.0)], -1).reshape(-1, 3)
    cams = [(ends, np.eye(4), k, (80, 100))]
    img = depth_images(cams)[0]
    assert (img[:, 50:] == np.float32(10)).all() and (img[:, :50] == 0).all()
    pts = np.array([[1.0, 0.0, 5.0],      # in front of the wall by 5 m: seen through
                    [1.0, 0.0, 9.5],      # 0.5 m in front: inside the band (0.4 + 0.4): not
                    [1.0, 0.0, 12.0],     # behind the wall
                    [-1.0, 0.0, 5.0],     # in front, but the pixel has no depth
                    [30.0, 0.0, 5.0],     # outside the image
                    [1.0, 0.0, -5.0]])    # behind the camera
    np.testing.assert_array_equal(seen_through(pts, cams, [img], 0.4, 0.04), [True, False, False, False, False,
                                                                              False])
    # an object the camera saw 3 m farther along +z than the points put it (it moved while the cameras fired):
    # 8 m is seen through as given (2 m before the wall) but lies behind the wall where the camera saw it; 5 m
    # is seen through either way
    back = np.eye(4)
    back[2, 3] = 3.0
    two = np.array([[1.0, 0.0, 8.0], [1.0, 0.0, 5.0]])
    np.testing.assert_array_equal(seen_through(two, cams, [img], 0.4, 0.04), [True, True])
    np.testing.assert_array_equal(seen_through(two, cams, [img], 0.4, 0.04, moves=[back]), [False, True])


def test_associate_flags_crossing_and_merged_matches():
    """Where two tracks' candidates are within ``ambiguity`` of each other (paths crossing, one mask over two
    objects) the matches are flagged; two cars 6 m apart are never flagged."""
    t = np.arange(10) * 0.5
    crossing = [[Detection(ti, np.array([-20 + 8 * ti, -0.5, 0])), Detection(ti, np.array([0, -20 + 8 * ti, 0]))]
                for ti in t]
    ids, amb = associate(crossing, ambiguity=1.0)
    flagged = {f for f, fa in enumerate(amb) if any(fa)}
    assert flagged and flagged <= {4, 5, 6}                         # around the crossing at t = 2.5 s
    assert len({i[0] for i in ids}) == 1 and len({i[1] for i in ids}) == 1
    apart = [[Detection(ti, np.array([8 * ti, 0, 0])), Detection(ti, np.array([8 * ti, 6, 0]))] for ti in t]
    assert not any(any(fa) for fa in associate(apart, ambiguity=1.0)[1])
    merged = [[Detection(ti, np.array([1.4 * ti, 0, 0])), Detection(ti, np.array([1.4 * ti, 0.8, 0]))] for ti in t]
    merged[4] = [Detection(t[4], np.array([1.4 * t[4], 0.4, 0]))]
    _, amb = associate(merged, gate_abs=0.6, gate_rel=0.5, ambiguity=1.0)
    assert amb[4] == [True]


def test_seen_through_matches_per_point_reference():
    """Random points, two rotated cameras with random depth images (some pixels empty), with and without
    per-camera motions, against a per-point loop of the rule in plain Python."""
    rng = np.random.default_rng(3)
    k = np.array([[80.0, 0.5, 40], [0, 80.0, 30], [0, 0, 1]])
    cams, images = [], []
    for yaw in (0.0, 0.7):
        c2g = np.eye(4)
        c2g[:3, :3] = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
        c2g[:3, 3] = rng.normal(size=3)
        img = rng.uniform(2, 20, (60, 80)).astype(np.float32)
        img[rng.random((60, 80)) < 0.2] = 0
        cams.append((np.zeros((0, 3)), np.linalg.inv(c2g), k, (60, 80)))
        images.append(img)
    pts = rng.uniform([-6, -5, 1], [6, 5, 22], (3000, 3))
    move = np.eye(4)
    move[:3, 3] = [0.3, 0.0, -0.5]

    def reference(moves):
        out = []
        for p in pts:
            seen = False
            for c, ((_, g2c, kk, (h, w)), img) in enumerate(zip(cams, images)):
                q = (g2c @ (moves[c] if moves else np.eye(4)) @ np.append(p, 1.0))[:3]
                if q[2] <= 1e-6:
                    continue
                u = int(np.floor(kk[0, 0] * q[0] / q[2] + kk[0, 1] * q[1] / q[2] + kk[0, 2]))
                v = int(np.floor(kk[1, 1] * q[1] / q[2] + kk[1, 2]))
                if not (0 <= u < w and 0 <= v < h) or img[v, u] <= 0:
                    continue
                r_obs = img[v, u] * np.linalg.norm(q) / q[2]
                seen |= bool(np.linalg.norm(q) < r_obs - (0.4 + 0.04 * r_obs))
            out.append(seen)
        return np.array(out)
    for moves in (None, [move, np.linalg.inv(move)]):
        got = seen_through(pts, cams, images, 0.4, 0.04, moves=moves)
        np.testing.assert_array_equal(got, reference(moves))
        assert 0.05 < got.mean() < 0.95


def test_downsample_cell_centroids_against_a_dict():
    """``objects.downsample``: one centroid per occupied cell (negative coordinates too), in the cells'
    lexicographic order, against grouping by a dict of floor indices."""
    from shelfocc.core.objects import downsample
    rng = np.random.default_rng(7)
    pts = rng.normal(0, 1.5, (500, 3)) + [-3.0, 2.0, 0.5]
    got = downsample(pts, 0.4)
    groups = {}
    for p in pts:
        groups.setdefault(tuple(np.floor(p / 0.4).astype(int)), []).append(p)
    want = np.array([np.mean(groups[k], axis=0) for k in sorted(groups)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert downsample(np.zeros((0, 3)), 0.4).shape == (0, 3)

