"""robustness/lidar_case.pin_parked_boxes: parked objects of hand-made keyframes get one global pose, moving ones
keep their boxes (closed form: the mean of the jittered centres and yaws)."""
import numpy as np
import pytest

from shelfocc.robustness.lidar_case import box_tracks, pin_parked_boxes


def _pose(x, y, yaw):
    m = np.eye(4)
    m[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    m[:3, 3] = [x, y, 0.0]
    return m


def _keyframes():
    """Five keyframes of an ego driving along x and turning a little; the LiDAR 1.8 m above the ego origin.
    A parked car at global (20, 5) whose annotated centre jitters by up to 10 cm and yaw by 1 degree; a car
    driving at 4 m/s along x from (10, -3). Returns ``(keyframes, {token: (global centres (5, 3), global
    yaws (5,))})``, the truth the boxes were made from."""
    rng = np.random.default_rng(0)
    l2e = np.eye(4)
    l2e[2, 3] = 1.8
    frames, truth = [], {'parked': ([], []), 'moving': ([], [])}
    for k in range(5):
        e2g = _pose(2.0 * k, 0.1 * k, 0.02 * k)
        g2l = np.linalg.inv(e2g @ l2e)
        boxes = []
        for tok, cen, yaw in (('parked', (20.0 + rng.uniform(-0.1, 0.1), 5.0 + rng.uniform(-0.1, 0.1), 0.0),
                               0.5 + np.deg2rad(rng.uniform(-1, 1))), ('moving', (10.0 + 2.0 * k, -3.0, 0.0), 0.0)):
            truth[tok][0].append(cen)
            truth[tok][1].append(yaw)
            c = g2l[:3, :3] @ np.array(cen) + g2l[:3, 3]
            head = g2l[:3, :3] @ np.array([np.cos(yaw), np.sin(yaw), 0.0])
            boxes.append([*c, 1.9, 4.5, 1.6, np.arctan2(head[1], head[0])])
        frames.append(dict(ego2global=e2g, lidar2ego=l2e, boxes=np.array(boxes),
                           box_tokens=np.array(['parked', 'moving'])))
    return frames, {t: (np.array(c), np.array(y)) for t, (c, y) in truth.items()}


def test_box_tracks_are_the_global_poses():
    frames, truth = _keyframes()
    tracks = box_tracks(frames)
    for tok, (cen, yaw) in truth.items():
        np.testing.assert_allclose([o[2] for o in tracks[tok]], cen, atol=1e-9)
        np.testing.assert_allclose([o[3] for o in tracks[tok]], yaw, atol=1e-9)


def test_parked_box_gets_its_mean_pose_and_the_mover_keeps_its_boxes():
    frames, truth = _keyframes()
    before = box_tracks(frames)
    out, parked = pin_parked_boxes(frames)
    assert parked == ['parked']
    after = box_tracks(out)
    cen, yaws = truth['parked']
    for _, _, c, yaw in after['parked']:
        np.testing.assert_allclose(c, cen.mean(axis=0), atol=1e-9)
        assert abs(yaw - np.arctan2(np.sin(yaws).mean(), np.cos(yaws).mean())) < 1e-9
    for (_, _, c0, y0), (_, _, c1, y1) in zip(before['moving'], after['moving']):
        np.testing.assert_allclose(c1, c0, atol=1e-12)
        assert y1 == y0
    # the sizes stay, and the input keyframes are not modified
    np.testing.assert_array_equal(out[2]['boxes'][:, 3:6], frames[2]['boxes'][:, 3:6])
    assert not np.array_equal(out[2]['boxes'][0], frames[2]['boxes'][0])


def test_thresholds_decide_what_is_parked():
    frames, _ = _keyframes()
    # a threshold below the jitter of the parked car: nothing is parked; above the mover's 8 m: both are
    assert pin_parked_boxes(frames, max_disp=0.01)[1] == []
    assert sorted(pin_parked_boxes(frames, max_disp=100.0, max_step=100.0)[1]) == ['moving', 'parked']


def test_pinned_objects_keep_their_points_on_the_real_keyframes(realdata):
    """``Accumulation(frames, placement)``: each object's points are gathered with its annotated boxes, only placed
    at the pinned ones. On the real keyframes a parked object then sits at one global place in every keyframe,
    and no point of any object is lost to the pinning (a shifting pedestrian keeps its points)."""
    from shelfocc.robustness.lidar_case import Accumulation, available, box_to_frame, load_keyframes
    if not available(realdata):
        pytest.skip('SurroundOcc keyframes missing')
    frames = load_keyframes(realdata)
    pinned, parked = pin_parked_boxes(frames)
    plain, placed = Accumulation(frames), Accumulation(frames, pinned)
    assert {t: sum(len(q) for q, _ in p) for t, p in placed.objects.items()} == \
        {t: sum(len(q) for q, _ in p) for t, p in plain.objects.items()}
    assert sum(len(lab) for _, lab in placed.own) == sum(len(lab) for _, lab in plain.own)
    tok = next(t for t in parked if t in placed.objects)
    loc = np.concatenate([q for q, _ in placed.objects[tok]])
    where = []
    for f in pinned:
        hit = [b for b, t in zip(f['boxes'], f['box_tokens']) if str(t) == tok]
        if hit:
            l2g = f['ego2global'] @ f['lidar2ego']
            where.append(box_to_frame(loc, hit[0]) @ l2g[:3, :3].T + l2g[:3, 3])
    assert len(where) >= 2
    for w in where[1:]:  # a box turns about its keyframe's LiDAR z axis, which the ego's pitch and roll tilt: mm
        np.testing.assert_allclose(w, where[0], atol=0.01)
