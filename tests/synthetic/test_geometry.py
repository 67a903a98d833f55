"""Synthetic scene geometry against closed forms: road frame, ground height field, solids, rig."""
import math

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.core.geometry import check_rigid
from shelfocc.synthetic.cameras import LIDAR2EGO, RIG, cam2ego, cam2img
from shelfocc.synthetic.config import DEFAULT_PROFILE
from shelfocc.synthetic.primitives import BOX, CYL, ELL, contains, make_prim
from shelfocc.synthetic.render import GROUND_ID, SKY, SKY_ID, build_bins, cast_rays
from shelfocc.synthetic.road import ground_hit, make_bands, make_road, road_coords, road_pose

ROAD = make_road(80.0, 50.0, 90.0)
BANDS = make_bands(DEFAULT_PROFILE)
DRIVE, SIDEWALK, TERRAIN = (CLASS_TO_ID[c] for c in ('driveable_surface', 'sidewalk', 'terrain'))


def _cast(prims, origin, dirs, t_max=500.0):
    prims = np.asarray(prims, dtype=np.float64).reshape(len(prims), -1)
    meta, start, items = build_bins(prims)
    return cast_rays(np.asarray(origin, float), np.asarray(dirs, float).reshape(-1, 3), t_max, prims,
                     meta, start, items, ROAD, BANDS)


def test_road_pose_closed_form():
    # straight piece: the x axis
    assert road_pose(ROAD, 30.0, -2.0) == pytest.approx((30.0, -2.0, 0.0))
    # arc: centre (80, 50), radius 50; a quarter of the way round (s = 80 + 50 * pi / 4)
    s = 80.0 + 50.0 * math.pi / 4
    x, y, h = road_pose(ROAD, s, 3.0)
    r = 50.0 - 3.0
    assert (x, y, h) == pytest.approx((80.0 + r * math.sin(math.pi / 4), 50.0 - r * math.cos(math.pi / 4),
                                       math.pi / 4))
    # after the turn: heading +y from (130, 50)
    x, y, h = road_pose(ROAD, 80.0 + 25.0 * math.pi + 10.0, -1.0)
    assert (x, y, h) == pytest.approx((131.0, 60.0, math.pi / 2))


@pytest.mark.parametrize('s,d', [(10.0, -7.5), (95.0, 4.0), (120.0, -11.0), (200.0, 2.5), (81.0, -20.0)])
def test_road_coords_inverts_pose(s, d):
    x, y, _ = road_pose(ROAD, s, d)
    assert road_coords(ROAD, x, y) == pytest.approx((s, d), abs=1e-9)


def test_ray_down_hits_road_and_sidewalk_tops():
    # road centre at s = 20 (y = 0), sidewalk on the right at y = -7.5 (top 0.15)
    t, c, nx, ny, nz = ground_hit(ROAD, BANDS, 20.0, 0.0, 10.0, 0.0, 0.0, -1.0, 1e3)
    assert (t, c, nz) == (pytest.approx(10.0), DRIVE, 1.0)
    t, c, _, _, _ = ground_hit(ROAD, BANDS, 20.0, -7.5, 10.0, 0.0, 0.0, -2.0, 1e3)
    assert t == pytest.approx((10.0 - 0.15) / 2.0) and c == SIDEWALK  # d scaled by 2: t halves
    t, c, _, _, _ = ground_hit(ROAD, BANDS, 20.0, -10.5, 3.0, 0.0, 0.0, -1.0, 1e3)
    assert (t, c) == (pytest.approx(3.0), TERRAIN)


def test_ray_hits_curb_face():
    # from above the road towards the right sidewalk (curb at y = -6): at y = -6 the ray is at
    # z = 0.1, below the sidewalk top (0.15), so it hits the vertical curb face after 4 m
    t, c, nx, ny, nz = ground_hit(ROAD, BANDS, 20.0, -2.0, 0.3, 0.0, -1.0, -0.05, 1e3)
    assert c == SIDEWALK and t == pytest.approx(4.0, abs=0.01)
    assert (nx, ny, nz) == pytest.approx((0.0, 1.0, 0.0), abs=1e-3)


def test_ray_up_is_sky():
    t, c, pid, _ = _cast([make_prim(BOX, 15, (50, 0, 5), (5, 5, 5))], (0, 0, 1.5), [(0.0, 0.1, 1.0)])
    assert np.isinf(t[0]) and c[0] == SKY and pid[0] == SKY_ID


def test_ray_at_building_face_depth():
    # box 10 m deep centred at x = 30: the near face is at x = 25
    prims = [make_prim(BOX, 15, (30.0, 0.0, 5.0), (5.0, 4.0, 5.0))]
    t, c, pid, n = _cast(prims, (0.0, 0.0, 1.5), [(1.0, 0.0, 0.0), (1.0, 0.1, 0.0)])
    assert t[0] == pytest.approx(25.0) and c[0] == 15 and pid[0] == 0
    assert t[1] == pytest.approx(25.0)  # un-normalised direction: t is the x (forward) distance
    assert n[0] == pytest.approx((-1.0, 0.0, 0.0), abs=1e-6)


def test_yawed_box_corner():
    # a unit square box rotated by 45 deg: its corner points at the ray, at 10 - sqrt(2)
    prims = [make_prim(BOX, 15, (10.0, 5.0, 1.0), (1.0, 1.0, 1.0), yaw=math.pi / 4)]
    t, _, _, _ = _cast(prims, (0.0, 5.0, 1.0), [(1.0, 0.0, 0.0)])
    assert t[0] == pytest.approx(10.0 - math.sqrt(2.0), abs=1e-9)


def test_cylinder_and_ellipsoid_depth():
    prims = [make_prim(CYL, 15, (20.0, 0.0, 3.0), (0.5, 0.5, 3.0)),
             make_prim(ELL, 16, (0.0, 30.0, 4.0), (2.0, 3.0, 1.5))]
    t, c, _, _ = _cast(prims, (0.0, 0.0, 2.0), [(1.0, 0.0, 0.0), (0.0, 1.0, 2.0 / 30.0)])
    assert (t[0], c[0]) == (pytest.approx(19.5), 15)
    # towards the ellipsoid centre (0, 30, 4): p(t) - centre = (t / 30 - 1) * (0, 30, 2), on the
    # surface when (1 - t / 30)^2 * ((30 / 3)^2 + (2 / 1.5)^2) = 1
    t_ref = 30.0 * (1.0 - 1.0 / math.sqrt(100.0 + (2 / 1.5) ** 2))
    assert (t[1], c[1]) == (pytest.approx(t_ref), 16)


def test_nearest_of_ground_and_solid():
    prims = [make_prim(BOX, 4, (10.0, 0.0, 0.75), (2.0, 1.0, 0.75))]
    # a ray down at 45 deg from z = 2 hits the road at x = 2 before the car
    t, c, pid, _ = _cast(prims, (0.0, 0.0, 2.0), [(1.0, 0.0, -1.0), (1.0, 0.0, -0.1)])
    assert (t[0], c[0], pid[0]) == (pytest.approx(2.0), DRIVE, GROUND_ID)
    assert (t[1], c[1]) == (pytest.approx(8.0), 4)


def test_contains_agrees_with_ray_entry():
    rng = np.random.default_rng(0)
    prims = [make_prim(BOX, 15, (0, 0, 0), (1.0, 2.0, 0.5), yaw=0.3), make_prim(CYL, 15, (0, 0, 0), (0.7, 0.7, 1.0)),
             make_prim(ELL, 16, (0, 0, 0), (1.0, 0.6, 0.8), yaw=-0.7)]
    for p in prims:
        # points just before/after the entry along random rays are outside/inside
        hits = 0
        for _ in range(60):
            o = rng.normal(size=3) * 6 + np.array([0, 0, 0])
            d = -o + rng.normal(size=3) * 0.3
            t, _, pid, _ = _cast([p], o, [d])
            if pid[0] != 0:  # missed, or the ground (z = 0 plane) came first
                continue
            hits += 1
            assert not contains(p, *(o + (t[0] - 1e-6) * d))
            assert contains(p, *(o + (t[0] + 1e-6) * d))
        assert hits >= 10


def test_rig_is_nuscenes_like():
    yaws = {c.name: c.yaw_deg for c in RIG}
    assert yaws == {'CAM_FRONT': 0.0, 'CAM_FRONT_RIGHT': -55.0, 'CAM_FRONT_LEFT': 55.0, 'CAM_BACK': 180.0,
                    'CAM_BACK_LEFT': 110.0, 'CAM_BACK_RIGHT': -110.0}
    for spec in RIG:
        m = check_rigid(cam2ego(spec))
        assert 1.5 <= m[2, 3] <= 1.9
        fwd = m[:3, 2]  # optical axis in the ego frame
        assert math.degrees(math.atan2(fwd[1], fwd[0])) == pytest.approx(spec.yaw_deg, abs=1e-6)
        assert m[:3, 1] @ np.array([0, 0, -1.0]) > 0.99  # image y points down
        k = cam2img(spec, (450, 800))
        assert k[0, 0] == pytest.approx(spec.focal / 2) and k[1, 2] == pytest.approx(spec.cy / 2)
    back = [c.focal for c in RIG if c.name == 'CAM_BACK'][0]
    assert back < min(c.focal for c in RIG if c.name != 'CAM_BACK')  # wider field of view
    check_rigid(LIDAR2EGO)


def test_rig_close_to_real_nuscenes_calibration():
    import os
    import pickle
    path = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'shared', 'realdata', 'mmdetection3d', 'demo',
                        'data', 'nuscenes', 'n015-2018-07-24-11-22-45+0800.pkl')
    if not os.path.isfile(path):
        pytest.skip('real nuScenes demo info not available')
    with open(path, 'rb') as f:
        real = pickle.load(f)['data_list'][0]['images']
    for spec in RIG:
        r = real[spec.name]
        m, mr = cam2ego(spec), np.asarray(r['cam2ego'])
        assert np.linalg.norm(m[:3, 3] - mr[:3, 3]) < 0.1
        cos = np.clip(np.trace(m[:3, :3].T @ mr[:3, :3]) / 2 - 0.5, -1, 1)
        assert math.degrees(math.acos(cos)) < 3.0  # rotation within 3 degrees
        k = cam2img(spec, (900, 1600))
        np.testing.assert_allclose(k, np.asarray(r['cam2img'])[:3, :3], rtol=0.02, atol=15)
