"""End-to-end engine runs on the hand-made toy scene (closed-form depth), checked against its
analytic geometry."""
import os
import zlib

import numpy as np

from shelfocc.core.classes import FREE
from shelfocc.core.grid import OCC3D_GRID
from shelfocc.fileio import load_labels
from shelfocc.labelgen.ablations import VARIANTS
from shelfocc.labelgen.config import build_config
from shelfocc.runs import label_file, run_labels

from . import toy_scene as ts


def _run(tmp_path, name, overrides=None, **scene_kw):
    root = tmp_path / 'in'
    info = str(root / 'infos.pkl')
    if not os.path.isfile(info) or scene_kw:
        info = ts.make_scene(str(root), **scene_kw)
    out = str(tmp_path / name)
    summary = run_labels(str(root), info, str(root / 'depth'), str(root / 'sem'), out,
                         build_config(None, overrides or {}), progress=False)
    assert not summary['failed'], summary['failed']
    return [load_labels(label_file(out, 'toy', f'toy-{f:03d}')) for f in range(3)]


def _truth(frame, with_car=False):
    """Analytic class of each voxel's contents in the frame's ego grid, as a dict of masks."""
    c = OCC3D_GRID.centers() + [2.0 * frame, 0, 0]  # global coordinates of centres
    half = OCC3D_GRID.voxel_size / 2
    road = np.abs(c[..., 2]) < half
    wall = (np.abs(c[..., 0] - ts.WALL_X) < half) & (np.abs(c[..., 1]) <= 15 + half) & \
        (c[..., 2] > -half) & (c[..., 2] < 4 + half)
    out = {'road': road, 'wall': wall}
    if with_car:
        lo, hi = ts.car_box(frame)
        out['car'] = np.all((c > lo - half) & (c < hi + half), axis=-1)
    return out


def _ground_recall(sem, xmax=18):
    c = OCC3D_GRID.centers()
    x, y = c[..., 0], c[..., 1]
    sel = (x > 6) & (x < xmax) & (np.abs(y) < 0.6 * (x - 1.5)) & (np.abs(c[..., 2]) < 0.2)
    return np.mean(sem[sel] == ts.ROAD)


def test_static_scene_matches_geometry(tmp_path):
    labs = _run(tmp_path, 'full')
    for f, lab in enumerate(labs):
        sem = lab['semantics']
        truth = _truth(f)
        occ = sem != FREE
        ok = (truth['road'] & (sem == ts.ROAD)) | (truth['wall'] & (sem == ts.WALL))
        assert occ.sum() > 500
        assert ok[occ].mean() > 0.98, f'frame {f}: precision {ok[occ].mean():.3f}'
        # the wall is recovered over the part both cameras see
        assert (sem[truth['wall']] == ts.WALL).sum() > 100
    assert _ground_recall(labs[0]['semantics']) > 0.9


def test_tolerance_band_protects_grazing_ground(tmp_path):
    # out to 34 m, where rows of the toy cameras are sparse and rays graze the road
    default = _ground_recall(_run(tmp_path, 'band')[0]['semantics'], 34)
    literal = _ground_recall(_run(tmp_path, 'literal', {'conf_filter': {
        'band_abs': 0.0, 'band_rel': 0.0, 'grazing_max_rel': 0.0}})[0]['semantics'], 34)
    unfiltered = _ground_recall(_run(tmp_path, 'none', {'conf_filter': {'enabled': False}})[0]['semantics'], 34)
    assert literal < default - 0.05 and default < unfiltered, (literal, default, unfiltered)


def _correct(sem, frame):
    """Voxels labelled with their true class (road or wall) in ``frame``."""
    t = _truth(frame)
    return (t['road'] & (sem == ts.ROAD)) | (t['wall'] & (sem == ts.WALL))


def test_temporal_accumulation_gains_coverage(tmp_path):
    """The same toy sequence with and without temporal accumulation (the ``no_temporal`` ablation):
    fusing the other frames' points labels far more true surface voxels per frame at the same
    precision, and the road just ahead of the last frame's cameras (below their field of view,
    seen by the earlier frames only) appears only with accumulation."""
    temporal = _run(tmp_path, 'temporal')
    single = _run(tmp_path, 'single', VARIANTS['no_temporal'][1])
    c = OCC3D_GRID.centers()
    near_road = _truth(2)['road'] & (c[..., 0] > 0) & (c[..., 0] < 8) & (np.abs(c[..., 1]) < 3)
    for f, (lt, ls) in enumerate(zip(temporal, single)):
        st, ss = lt['semantics'], ls['semantics']
        nt, ns = int(_correct(st, f).sum()), int(_correct(ss, f).sum())
        assert nt > 1.3 * ns, f'frame {f}: {nt} true surface voxels with accumulation, {ns} without'
        for sem in (st, ss):
            assert _correct(sem, f)[sem != FREE].mean() > 0.98
    recall = [np.mean(lab[2]['semantics'][near_road] == ts.ROAD) for lab in (temporal, single)]
    assert recall[0] > recall[1] + 0.3, recall


def test_visibility_mask(tmp_path):
    lab = _run(tmp_path, 'vis')[0]
    vis = lab['mask_camera'].astype(bool)
    c = OCC3D_GRID.centers()
    assert not vis[c[..., 0] < 0].any()                    # behind both cameras: outside every frustum
    behind_wall = (c[..., 0] > ts.WALL_X + 0.6) & (np.abs(c[..., 1]) < 5) & (c[..., 2] > 0.3) & (c[..., 2] < 3.5)
    assert not vis[behind_wall].any()
    ahead = (c[..., 0] > 8) & (c[..., 0] < 16) & (np.abs(c[..., 1]) < 2) & (c[..., 2] > 0.3) & (c[..., 2] < 1.5)
    assert vis[ahead].all()                                 # free air in front of the camera
    wall_face = (lab['semantics'] == ts.WALL)
    assert vis[wall_face].mean() > 0.9                      # first occupied voxel on a ray is visible
    assert np.array_equal(lab['mask_lidar'], lab['mask_camera'])


def _outliers(f, cam, depth, sem):
    rng = np.random.default_rng(zlib.crc32(f'{f}/{cam}'.encode()))  # stable across processes
    bad = rng.random(depth.shape) < 0.05
    depth = depth.copy()
    depth[bad & (depth > 0)] *= rng.uniform(0.3, 0.8, depth.shape)[bad & (depth > 0)]
    return depth, sem


def _false_positive_rate(labs, with_car=False):
    rates = []
    for f, lab in enumerate(labs):
        sem = lab['semantics']
        t = _truth(f, with_car)
        ok = (t['road'] & (sem == ts.ROAD)) | (t['wall'] & (sem == ts.WALL))
        if with_car:
            ok |= t['car'] & (sem == ts.CAR)
        rates.append(1 - ok[sem != FREE].mean())
    return float(np.mean(rates))


def test_confidence_filter_removes_floating_outliers(tmp_path):
    full = _false_positive_rate(_run(tmp_path, 'full', corrupt=_outliers))
    nofilt = _false_positive_rate(_run(tmp_path, 'nofilt', {'conf_filter': {'enabled': False}}))
    assert nofilt > 0.05
    assert full < nofilt / 3, (full, nofilt)


def test_dynamic_objects_do_not_smear(tmp_path):
    dyn = _run(tmp_path, 'dyn', with_car=True)
    nodyn = _run(tmp_path, 'nodyn', {'dynamic': {'enabled': False}})
    def car_outside(labs):
        return sum(int(((lab['semantics'] == ts.CAR) & ~_truth(f, True)['car']).sum()) for f, lab in enumerate(labs))
    def car_inside(labs):
        return sum(int(((lab['semantics'] == ts.CAR) & _truth(f, True)['car']).sum()) for f, lab in enumerate(labs))
    assert car_inside(dyn) > 20
    assert car_outside(dyn) <= 0.1 * car_inside(dyn)
    assert car_outside(nodyn) > 2 * max(car_outside(dyn), 1)


def test_deterministic(tmp_path):
    a = _run(tmp_path, 'a', corrupt=_outliers)
    b = _run(tmp_path, 'b')
    for la, lb in zip(a, b):
        for k in la:
            assert np.array_equal(la[k], lb[k])
