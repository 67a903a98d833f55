"""Real-geometry case of the robustness suite: SurroundOcc LiDAR keyframes of ../shared/realdata
rendered into the nuScenes cameras (skipped where that folder is absent)."""
import os

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID, FREE, IGNORE
from shelfocc.core.geometry import scale_intrinsics, unproject_depth
from shelfocc.core.grid import OCC3D_GRID
from shelfocc.fileio import load_depth, load_labels, load_semantics
from shelfocc.fileio.infos import load_infos

ROAD = CLASS_TO_ID['driveable_surface']
MAP_HW = (112, 200)


@pytest.fixture(scope='module')
def case(realdata, tmp_path_factory):
    from shelfocc.robustness import lidar_case
    from shelfocc.synthetic.profiles import fm_profile
    if not lidar_case.available(realdata):
        pytest.skip('SurroundOcc keyframes or the nuScenes camera rig missing from ../shared/realdata')
    out = lidar_case.build_lidar_case(str(tmp_path_factory.mktemp('real')), realdata, map_hw=MAP_HW,
                                      profiles={'default': fm_profile('default')}, frames=3)
    return out


def test_ego_heights_join_the_grounds(realdata):
    from shelfocc.robustness.lidar_case import _ground_cells, available, ego_heights, load_keyframes
    if not available(realdata):
        pytest.skip('SurroundOcc keyframes missing')
    frames = load_keyframes(realdata)
    z = ego_heights(frames)
    raw, fixed = [], []
    for j in range(1, len(frames)):
        for dz, acc in ((0.0, raw), (z[j] - z[j - 1], fixed)):
            a, b = _ground_cells(frames[j - 1], 0.0), _ground_cells(frames[j], dz)
            common = set(a) & set(b)
            acc.append(np.median([b[c] - a[c] for c in common]))
    assert np.median(np.abs(raw)) > 0.1  # the z = 0 ego poses miss the slope ...
    assert np.max(np.abs(fixed)) < 0.03  # ... the restored heights join the grounds


def test_gt_layout_and_masks(case):
    _, infos = load_infos(case['info_file'])
    assert len(infos) == 3 and all(len(i['images']) == 6 for i in infos)
    for info in infos:
        lab = load_labels(os.path.join(case['root'], info['occ_path'], 'labels.npz'))
        sem, cam = lab['semantics'], lab['mask_camera'].astype(bool)
        road_z = np.nonzero(sem == ROAD)[2]
        assert np.isin(road_z, (1, 2)).mean() > 0.9  # the road lies around z index 2 (ego z ~ 0)
        assert 0.03 < cam.mean() < 0.4
        assert ((sem != FREE) & cam).sum() > 1000


def test_clean_render_lands_in_gt_voxels(case):
    _, infos = load_infos(case['info_file'])
    info = infos[1]
    gt = load_labels(os.path.join(case['root'], info['occ_path'], 'labels.npz'))['semantics']
    occ = gt != FREE
    near = occ.copy()  # one voxel of tolerance
    for ax in range(3):
        for s in (-1, 1):
            near |= np.roll(occ, s, axis=ax)
    hits, agree, n = 0, 0, 0
    for ci in info['images'].values():
        stem = os.path.splitext(ci['img_path'])[0]
        d, _ = load_depth(os.path.join(case['maps']['gt'][0], stem + '.npz'))
        s = load_semantics(os.path.join(case['maps']['gt'][1], stem + '.png'))
        k = scale_intrinsics(np.asarray(ci['cam2img']), MAP_HW[1] / ci['width'], MAP_HW[0] / ci['height'])
        pts, pix = unproject_depth(d, k, np.asarray(ci['cam2ego']))  # cameras sit at the frame's ego pose
        idx, inside = OCC3D_GRID.points_to_indices(pts)
        i = idx[inside]
        n += len(i)
        hits += near[i[:, 0], i[:, 1], i[:, 2]].sum()
        agree += (gt[i[:, 0], i[:, 1], i[:, 2]] == s.reshape(-1)[pix][inside]).sum()
        assert (s[d <= 0] == IGNORE).all() and (s[d > 0] != IGNORE).all()
    assert n > 10000
    assert hits / n > 0.9
    assert agree / n > 0.5


def test_noisy_maps_keep_the_render_coverage(case):
    _, infos = load_infos(case['info_file'])
    ci = infos[0]['images']['CAM_FRONT']
    stem = os.path.splitext(ci['img_path'])[0]
    d, _ = load_depth(os.path.join(case['maps']['gt'][0], stem + '.npz'))
    dn, conf = load_depth(os.path.join(case['maps']['default'][0], stem + '.npz'))
    sn = load_semantics(os.path.join(case['maps']['default'][1], stem + '.png'))
    holes = d <= 0
    sky = holes & (dn > 0)  # the render's sky gets the model's bogus depth, labelled 255 or
    assert np.isin(sn[sky], (IGNORE, CLASS_TO_ID['manmade'], CLASS_TO_ID['vegetation'])).all()  # hallucinated
    valid = (d > 0) & (dn > 0)
    assert valid.sum() > 0.9 * (d > 0).sum()
    r = dn[valid] / d[valid]
    assert 0.8 < np.median(r) < 1.2 and np.std(np.log(r)) > 0.01
