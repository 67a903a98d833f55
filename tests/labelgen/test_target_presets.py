"""Other grid presets end to end on the synthetic sequence: Occ3D-Waymo classes, SSCBench-KITTI-360's grid
and classes, and a hand-made grid.

The sequence is relabelled into Occ3D-Waymo ids by a hand-written class table (GT and semantic caches,
shelfocc/synthetic/relabel.py), labelled with ``target.preset='occ3d-waymo'`` and scored with that list.
References: the Occ3D-nuScenes labels of the same caches (the table sends exactly the nuScenes dynamic
classes to the Waymo dynamic ones and the ground classes to road/walkable, so occupancy and masks must
be identical voxel for voxel), a brute-force confusion matrix, and the default grid cropped to a
hand-made window. Calibration is off in the runs compared: its pilot fusion spans the scene grid,
which the output grid sets, so its factors (not the geometry) depend on the grid's extent; so is the
motion split in the window comparison (it scores each object by its voxels inside the output grid).
SSCBench-KITTI-360 (0.2 m voxels, free = 0) is compared with Occ3D-nuScenes classes on the same grid; the
table merges classes with different thin-class pass ratios (barrier and traffic_cone into other-object),
so both runs give those classes one ratio, and the motion split (class groups by name) is off in both.
Its GT is the synthetic world voxelized again on the 0.2 m grid (synthetic/relabel.py).
"""
import json
import os

import numpy as np
import pytest

from shelfocc.core.classes import OCC3D_NUSCENES, OCC3D_WAYMO, SSCBENCH_KITTI360
from shelfocc.core.grid import SSCBENCH_KITTI360_GRID
from shelfocc.fileio import InputError, load_labels
from shelfocc.fileio.paths import find_label_files
from shelfocc.labelgen.config import build_config, config_hash
from shelfocc.runs import run_labels
from shelfocc.runs.plan import check_semantic_class_list
from shelfocc.scoring import evaluate_label_dirs, target_from_meta
from shelfocc.synthetic import generate, load_config
from shelfocc.synthetic.relabel import NUSCENES_TO_KITTI360, NUSCENES_TO_WAYMO, relabel_root

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
NO_CAL = {'calibration': {'depth_scale': False}}
# barrier (nuScenes factor 3) is general_object in Waymo ids; others, the other general_object, is absent
WAYMO = {'target': {'preset': 'occ3d-waymo'}, 'conf_filter': {'class_pass_ratio': {'general_object': 3.0}}, **NO_CAL}
WINDOW = (-20.0, -20.0, -1.0, 20.0, 24.0, 5.4)  # voxels 50..150 x 50..160 x all of the default grid
NO_MOTION = dict(NO_CAL, motion={'enabled': False})
KITTI = dict(NO_MOTION, target={'preset': 'sscbench-kitti360'}, conf_filter={'class_pass_ratio': {'other-object': 3.0}})
NUS_ON_KITTI_GRID = dict(NO_MOTION, pc_range=SSCBENCH_KITTI360_GRID.pc_range, voxel_size=0.2,
                         conf_filter={'class_pass_ratio': {'others': 3.0, 'barrier': 3.0, 'traffic_cone': 3.0}})


@pytest.fixture(scope='module')
def synth(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synth'))
    cfg = load_config(os.path.join(REPO, 'configs', 'synthetic', 'tiny.py'), num_frames=4,
                      cameras=('CAM_FRONT', 'CAM_BACK', 'CAM_FRONT_LEFT'), map_hw=(225, 400), image_hw=(225, 400))
    generate(cfg, root, progress=False)
    relabel_root(root, 'occ3d-waymo')
    relabel_root(root, 'sscbench-kitti360')
    out = {}
    for name, sem, overrides in (('nus', 'gt', NO_CAL), ('waymo', 'gt_occ3d-waymo', WAYMO),
                                 ('full', 'gt', NO_MOTION), ('window', 'gt', dict(NO_MOTION, pc_range=WINDOW)),
                                 ('kitti', 'gt_sscbench-kitti360', KITTI), ('nus_kitti_grid', 'gt', NUS_ON_KITTI_GRID)):
        out[name] = str(tmp_path_factory.mktemp(name))
        summary = run_labels(root, os.path.join(root, 'infos', 'shelfocc_synthetic_infos.pkl'),
                             os.path.join(root, 'depth', 'gt'), os.path.join(root, 'semantics', sem), out[name],
                             build_config(None, overrides), progress=False)
        assert not summary['failed'], summary
    return root, out


def _labels(folder, shape=(200, 200, 16), n=18):
    return {k: load_labels(p, shape, n) for k, p in find_label_files(os.path.join(folder, 'gts')).items()}


def test_relabelled_caches_follow_the_table(synth):
    root, _ = synth
    by_name = {OCC3D_NUSCENES.names.index(a): OCC3D_WAYMO.names.index(b) for a, b in NUSCENES_TO_WAYMO.items()}
    for key, path in list(find_label_files(os.path.join(root, 'gts')).items())[:2]:
        src = load_labels(path)['semantics']
        dst = load_labels(find_label_files(os.path.join(root, 'gts_occ3d-waymo'))[key], num_classes=16)['semantics']
        for c in np.unique(src):
            assert np.all(dst[src == c] == by_name[int(c)])


def test_waymo_preset_labels_meta_and_eval(synth):
    root, out = synth
    nus, way = _labels(out['nus']), _labels(out['waymo'], n=16)
    assert set(nus) == set(way) and len(way) == 4
    for key in nus:
        a, b = nus[key], way[key]
        assert b['semantics'].max() <= 15 and (b['semantics'] == 15).any()
        # same geometry and masks, voxel for voxel; classes through the table where the vote agrees
        assert np.array_equal(a['semantics'] != 17, b['semantics'] != 15)
        assert np.array_equal(a['mask_camera'], b['mask_camera']) and np.array_equal(a['mask_lidar'], b['mask_lidar'])
    meta = json.load(open(os.path.join(out['waymo'], 'meta.json')))
    assert meta['preset'] == 'occ3d-waymo' and meta['config']['target']['preset'] == 'occ3d-waymo'
    assert meta['grid'] == {'pc_range': [-40.0, -40.0, -1.0, 40.0, 40.0, 5.4], 'voxel_size': 0.4,
                            'shape': [200, 200, 16]}
    assert meta['classes']['names'] == list(OCC3D_WAYMO.names) and meta['classes']['free'] == 15
    assert meta['classes']['dynamic'] == ['vehicle', 'pedestrian', 'cyclist', 'bicycle', 'motorcycle']
    assert meta['config_hash'] == config_hash(build_config(None, WAYMO)) != config_hash(build_config(None, NO_CAL))
    # eval follows the list: a 16 x 16 confusion over the GT camera mask, against a brute-force count
    classes, shape = target_from_meta(os.path.join(out['waymo'], 'meta.json'))
    res = evaluate_label_dirs(out['waymo'], os.path.join(root, 'gts_occ3d-waymo'), class_set=classes,
                              grid_shape=shape, progress=False)
    ref = np.zeros((16, 16), np.int64)
    for key, gt_path in find_label_files(os.path.join(root, 'gts_occ3d-waymo')).items():
        gt = load_labels(gt_path, num_classes=16)
        sel = gt['mask_camera'].astype(bool)
        np.add.at(ref, (gt['semantics'][sel].astype(np.int64), way[key]['semantics'][sel].astype(np.int64)), 1)
    assert np.array_equal(np.array(res['confusion']), ref)
    tp = np.diag(ref)
    iou = tp / np.maximum(ref.sum(0) + ref.sum(1) - tp, 1)
    present = (ref.sum(0) + ref.sum(1))[:15] > 0
    assert res['occ3d']['miou'] == pytest.approx(iou[:15][present].mean())
    assert set(res['occ3d']['iou']) == set(OCC3D_WAYMO.names)
    assert res['occ3d']['iou']['vehicle'] > 0.5 and res['occ3d']['iou']['road'] > 0.5  # perfect caches
    with pytest.raises(InputError, match='outside 0..15'):  # nuScenes GT read as Waymo labels
        evaluate_label_dirs(out['waymo'], os.path.join(root, 'gts'), class_set=OCC3D_WAYMO, progress=False)


def test_hand_made_grid_is_the_default_grid_cropped(synth):
    _, out = synth
    full, win = _labels(out['full']), _labels(out['window'], shape=(100, 110, 16))
    meta = json.load(open(os.path.join(out['window'], 'meta.json')))
    assert meta['grid']['shape'] == [100, 110, 16] and meta['preset'] == 'occ3d-nuscenes'
    for key in full:
        assert np.array_equal(full[key]['semantics'][50:150, 50:160], win[key]['semantics'])


def test_semantic_cache_of_another_class_list_is_refused(tmp_path):
    (tmp_path / 'meta.json').write_text(json.dumps({'kind': 'grounded_sam', 'vocabulary': 'v.json'}))
    check_semantic_class_list(str(tmp_path), build_config(None))        # nuScenes vocabulary, nuScenes engine
    with pytest.raises(InputError, match='holds occ3d-nuscenes class ids.*occ3d-waymo'):
        check_semantic_class_list(str(tmp_path), build_config(None, {'target': {'preset': 'occ3d-waymo'}}))
    (tmp_path / 'meta.json').write_text(json.dumps({'kind': 'grounded_sam', 'class_list': 'occ3d-waymo'}))
    check_semantic_class_list(str(tmp_path), build_config(None, {'target': {'preset': 'occ3d-waymo'}}))


def test_preset_config_validation():
    w = build_config(None, {'target': {'preset': 'occ3d-waymo'}})
    assert w.target.class_names == OCC3D_WAYMO.names and w.target.free == 15
    assert w.dynamic.classes == OCC3D_WAYMO.dynamic and w.ground.classes == ('road', 'walkable')
    # a preset's values come first: a file or --cfg-options still set anything
    assert build_config(None, {'target': {'preset': 'occ3d-waymo'}, 'ground': {'classes': ['road']}}
                        ).ground.classes == ('road',)
    with pytest.raises(ValueError, match="voting.priority: unknown classes \\['car'\\] for the occ3d-waymo"):
        build_config(None, {'target': {'preset': 'occ3d-waymo'}, 'voting': {'priority': ['car']}})
    with pytest.raises(ValueError, match='unknown preset'):
        build_config(None, {'target': {'preset': 'kitti'}})
    with pytest.raises(ValueError, match='whole number'):
        build_config(None, {'pc_range': (-40, -40, -1, 40, 40, 5.5)})
    shipped = build_config(os.path.join(REPO, 'configs', 'labelgen', 'shelfocc_occ3d-waymo.py'))
    assert shipped.to_dict() == w.to_dict()
    k = build_config(None, {'target': {'preset': 'sscbench-kitti360'}})
    assert k.target.class_names == SSCBENCH_KITTI360.names and k.target.free == 0 and k.voxel_size == 0.2
    assert k.pc_range == SSCBENCH_KITTI360_GRID.pc_range and k.dynamic.classes == SSCBENCH_KITTI360.dynamic
    shipped = build_config(os.path.join(REPO, 'configs', 'labelgen', 'shelfocc_sscbench-kitti360.py'))
    assert shipped.to_dict() == k.to_dict()


def test_kitti360_preset_grid_labels_meta_and_eval(synth):
    root, out = synth
    shape = (256, 256, 32)
    nus, kit = _labels(out['nus_kitti_grid'], shape), _labels(out['kitti'], shape, 19)
    assert set(nus) == set(kit) and len(kit) == 4
    for key in nus:
        a, b = nus[key], kit[key]
        assert b['semantics'].max() <= 18 and (b['semantics'] == 0).any()
        assert np.array_equal(a['semantics'] != 17, b['semantics'] != 0)       # free is 0 in this list
        assert np.array_equal(a['mask_camera'], b['mask_camera']) and np.array_equal(a['mask_lidar'], b['mask_lidar'])
    meta = json.load(open(os.path.join(out['kitti'], 'meta.json')))
    assert meta['preset'] == 'sscbench-kitti360'
    assert meta['grid'] == {'pc_range': [0.0, -25.6, -2.0, 51.2, 25.6, 4.4], 'voxel_size': 0.2, 'shape': [256, 256, 32]}
    assert meta['classes']['names'] == list(SSCBENCH_KITTI360.names) and meta['classes']['free'] == 0
    assert meta['classes']['averaged'] == list(SSCBENCH_KITTI360.names[1:])
    # GT voxelized again on the 0.2 m grid: the synthetic road surface (z = 0, a 0.2 m slab below it) fills
    # exactly the layer floor((-0.1 - (-2)) / 0.2) = 9; classes through the table
    gt_root = os.path.join(root, 'gts_sscbench-kitti360')
    road = SSCBENCH_KITTI360.names.index('road')
    by_id = {SSCBENCH_KITTI360.names.index(NUSCENES_TO_KITTI360[n]) for n in OCC3D_NUSCENES.names}
    ref = np.zeros((19, 19), np.int64)
    for key, gt_path in find_label_files(gt_root).items():
        gt = load_labels(gt_path, shape, 19)
        assert set(np.unique(np.nonzero(gt['semantics'] == road)[2])) == {9}
        assert set(np.unique(gt['semantics'])) <= by_id
        sel = gt['mask_camera'].astype(bool)
        np.add.at(ref, (gt['semantics'][sel].astype(np.int64), kit[key]['semantics'][sel].astype(np.int64)), 1)
    classes, grid_shape = target_from_meta(os.path.join(out['kitti'], 'meta.json'))
    assert grid_shape == shape
    res = evaluate_label_dirs(out['kitti'], gt_root, class_set=classes, grid_shape=shape, progress=False)
    assert np.array_equal(np.array(res['confusion']), ref)
    tp = np.diag(ref)
    iou = tp / np.maximum(ref.sum(0) + ref.sum(1) - tp, 1)
    present = (ref.sum(0) + ref.sum(1))[1:] > 0
    assert res['occ3d']['miou'] == pytest.approx(iou[1:][present].mean())
    occ_tp = ref[1:, 1:].sum()
    assert res['occ3d']['geo_iou'] == pytest.approx(occ_tp / (occ_tp + ref[0, 1:].sum() + ref[1:, 0].sum()))
    assert res['occ3d']['iou']['building'] > 0.5                                # perfect caches
