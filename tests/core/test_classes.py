"""Class lists and grid presets: validation, published definitions, and the voting / metric code on a
class list other than Occ3D-nuScenes (hand-made cases and brute-force references)."""
import numpy as np
import pytest

from shelfocc.core.classes import CLASS_SETS, OCC3D_NUSCENES, OCC3D_WAYMO, SSCBENCH_KITTI360, ClassSet, get_class_set
from shelfocc.core.grid import GRID_PRESETS, VoxelGrid, get_grid
from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
from shelfocc.core.voting import vote, weight_vector

# Occ3D README (github.com/Tsinghua-MARS-Lab/Occ3D), "Occ3D-Waymo": classes 0..14, 15 = free
WAYMO_README = ('TYPE_GENERALOBJECT, TYPE_VEHICLE, TYPE_PEDESTRIAN, TYPE_SIGN, TYPE_CYCLIST, TYPE_TRAFFIC_LIGHT, '
                'TYPE_POLE, TYPE_CONSTRUCTION_CONE, TYPE_BICYCLE, TYPE_MOTORCYCLE, TYPE_BUILDING, TYPE_VEGETATION, '
                'TYPE_TREE_TRUNK, TYPE_ROAD, TYPE_WALKABLE')
# SSCBench (github.com/ai4ce/SSCBench), kitti_360_benchmark.yaml, learning_map_inv comments for 0..18
SSCBENCH_YAML = ('"unlabeled", "car", "bicycle", "motorcycle", "truck", "other-vehicle", "person", "road", "parking", '
                 '"sidewalk", "other-ground", "building", "fence", "vegetation", "terrain", "pole", "traffic-sign", '
                 '"other-structure", "other-object"')


def test_presets_are_the_published_lists():
    readme = [n.strip()[len('TYPE_'):].lower() for n in WAYMO_README.split(',')]
    readme[0] = 'general_object'  # TYPE_GENERALOBJECT, spelled with an underscore here
    assert OCC3D_WAYMO.names == tuple(readme) + ('free',) and OCC3D_WAYMO.free == 15
    assert OCC3D_WAYMO.num_classes == 16 and OCC3D_WAYMO.averaged_ids == tuple(range(15))
    assert OCC3D_NUSCENES.free == 17 and OCC3D_NUSCENES.hist_width == 17 and len(OCC3D_NUSCENES.names) == 18
    for name in ('occ3d-nuscenes', 'occ3d-waymo'):
        assert get_grid(name).shape == (200, 200, 16) and get_grid(name).pc_range == (-40, -40, -1, 40, 40, 5.4)
    for name in CLASS_SETS:
        assert set(get_class_set(name).dynamic) <= set(get_class_set(name).semantic_names)
    assert set(GRID_PRESETS) == set(CLASS_SETS)
    yaml = [n.strip().strip('"') for n in SSCBENCH_YAML.split(',')]
    assert SSCBENCH_KITTI360.names == ('empty',) + tuple(yaml[1:]) and SSCBENCH_KITTI360.free == 0  # 0 scored as empty
    assert SSCBENCH_KITTI360.num_classes == 19 and SSCBENCH_KITTI360.averaged_ids == tuple(range(1, 19))
    # SSCBench-KITTI-360 README: 256x256x32 voxels of 0.2 m; configs: point_cloud_range [0, -25.6, -2, 51.2, 25.6, 4.4]
    kitti = get_grid('sscbench-kitti360')
    assert kitti.shape == (256, 256, 32) and kitti.voxel_size == 0.2
    assert kitti.pc_range == (0.0, -25.6, -2.0, 51.2, 25.6, 4.4)


@pytest.mark.parametrize('kwargs,match', [
    (dict(names=('a', 'a', 'free'), free=2), 'unique'),
    (dict(names=('a', 'free'), free=2), 'free id'),
    (dict(names=('a', 'free'), free=True), 'free id'),
    (dict(names=('a',), free=0), '2..255'),
    (dict(names=('a', 'b', 'free'), free=2, dynamic=('free',)), 'dynamic'),
    (dict(names=('a', 'b', 'free'), free=2, averaged=('c',)), 'averaged'),
])
def test_invalid_class_lists(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ClassSet('custom', **kwargs)
    with pytest.raises(KeyError, match='presets'):
        get_class_set('kitti')
    with pytest.raises(KeyError, match="unknown class 'car' for class list 'occ3d-waymo'"):
        OCC3D_WAYMO.ids(['car'])


def _brute_force_index(grid, p):
    """The voxel whose half-open box holds ``p`` (None outside): per axis, a search over every cell's
    interval (the grid is a product of them), boxes from the corner and the voxel size."""
    out = []
    for a in range(3):
        edges = [grid.pc_range[a] + k * grid.voxel_size for k in range(grid.shape[a] + 1)]
        cell = [k for k in range(grid.shape[a]) if edges[k] <= p[a] < edges[k + 1]]
        if not cell:
            return None
        out.append(cell[0])
    return tuple(out)


def test_grid_preset_indices_match_brute_force():
    rng = np.random.default_rng(0)
    for grid in (get_grid('occ3d-waymo'), VoxelGrid((-2.0, 0.0, -1.0, 2.0, 1.2, 0.6), 0.4)):
        pts = rng.uniform(grid.lower - 0.5, grid.upper + 0.5, size=(300, 3))
        pts[:2] = [grid.lower, grid.upper]  # the half-open box: its lower corner in, its upper corner out
        idx, inside = grid.points_to_indices(pts)
        for p, i, ok in zip(pts, idx, inside):
            ref = _brute_force_index(grid, p)
            assert ok == (ref is not None) and (not ok or tuple(i) == ref)
    assert get_grid('occ3d-waymo').to_dict() == {'pc_range': [-40.0, -40.0, -1.0, 40.0, 40.0, 5.4],
                                                 'voxel_size': 0.4, 'shape': [200, 200, 16]}


def test_vote_on_a_list_whose_free_id_is_zero():
    """A hand-made list with free first (as SSCBench's 'empty' = 0): free voxels get 0, the column stays out."""
    cs = ClassSet('free-first', ('empty', 'car', 'road', 'pole'), free=0, dynamic=('car',))
    assert cs.hist_width == 4 and cs.semantic_ids == (1, 2, 3)
    hist = np.array([[0, 0, 0, 0], [0, 3, 1, 0], [0, 1, 5, 2], [0, 0, 0, 1]], dtype=np.int32)
    w = weight_vector({'pole': 3.0}, cs)
    assert w.tolist() == [1.0, 1.0, 1.0, 3.0]
    out = vote(hist, w, min_points=1, priority=cs.ids(['pole']), min_share=0.25, free=cs.free)
    # voxel 2: pole holds 2 of 8 points (>= 25 %), priority wins; voxel 3: a single pole point
    assert out.tolist() == [0, 1, 3, 3]
    with pytest.raises(ValueError, match='free id 0'):
        vote(np.array([[1, 0, 0, 0]]), free=0)


def test_scores_follow_the_class_list():
    """Waymo labels: a 16 x 16 matrix, mIoU over 0..14, geometric IoU with free 15, against loops."""
    rng = np.random.default_rng(1)
    gt = rng.integers(0, 16, size=(6, 7, 5))
    pred = np.where(rng.random(gt.shape) < 0.7, gt, rng.integers(0, 16, size=gt.shape))
    mask = rng.random(gt.shape) < 0.8
    hist = occ3d_confusion(gt, pred, mask, num_classes=16)
    ref = np.zeros((16, 16), np.int64)
    for g, p, m in zip(gt.ravel(), pred.ravel(), mask.ravel()):
        ref[g, p] += m
    assert np.array_equal(hist, ref)
    s = occ3d_scores(hist, class_set=OCC3D_WAYMO)
    ious = []
    for c in range(15):
        tp = ref[c, c]
        fp, fn = ref[:, c].sum() - tp, ref[c, :].sum() - tp
        ious.append(tp / (tp + fp + fn) if tp + fp + fn else np.nan)
        assert s['iou'][OCC3D_WAYMO.names[c]] == pytest.approx(ious[-1], nan_ok=True)
    assert s['miou'] == pytest.approx(np.nanmean(ious))
    occ_g, occ_p = (gt != 15) & mask, (pred != 15) & mask
    assert s['geo_iou'] == pytest.approx((occ_g & occ_p).sum() / (occ_g | occ_p).sum())
    assert s['classes'] == 'occ3d-waymo' and 'miou_15' not in s
    with pytest.raises(ValueError, match='16, 16'):
        occ3d_scores(np.zeros((18, 18)), class_set=OCC3D_WAYMO)
    # the default list is scored as before, with its main mean under 'miou' too
    n = occ3d_scores(occ3d_confusion(gt % 18, pred % 18, mask))
    assert n['miou'] == n['miou_17']
