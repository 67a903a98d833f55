"""Every shipped config loads, builds its datasets on the tiny fixture, and builds its model."""
import glob
import os
import os.path as osp

import pytest

from tests._deps import require

require('mmdet3d')

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
CONFIGS = sorted(glob.glob(osp.join(REPO, 'configs', 'shelfocc', '*.py')))


def _relabelled(root, src, class_list):
    """``src`` (a label root of the fixture) in the ids of ``class_list``, written once beside it."""
    from shelfocc.core.classes import CLASS_SETS
    from shelfocc.fileio import load_labels, save_labels
    from shelfocc.fileio.paths import find_label_files, label_path
    from shelfocc.synthetic.relabel import CLASS_TABLES, class_lut
    out = root / f'{src.name}_{class_list}_{src.parent.name}'
    if not out.exists():
        lut = class_lut(CLASS_TABLES[class_list], CLASS_SETS[class_list])
        for (scene, token), path in find_label_files(str(src)).items():
            lab = load_labels(path)
            save_labels(label_path(str(out), scene, token), **dict(lab, semantics=lut[lab['semantics']]),
                        num_classes=CLASS_SETS[class_list].num_classes)
    return out


def _retarget(ds_cfg, root):
    """Point a dataset config at the fixture, keeping its label prefix (linked into the fixture; a
    dataset of another ``class_list`` gets the fixture's labels in that list's ids)."""
    occ = ds_cfg.data_prefix['occ']
    link = root / occ
    if not link.exists():
        os.makedirs(link.parent, exist_ok=True)
        src = root / 'shelfocc' / 'gts' if 'shelfocc' in occ else root / 'gts'
        class_list = ds_cfg.get('class_list', 'occ3d-nuscenes')
        os.symlink(src if class_list == 'occ3d-nuscenes' else _relabelled(root, src, class_list), link)
    ds_cfg.data_root = str(root)
    ds_cfg.ann_file = 'infos/tiny_infos.pkl'
    ds_cfg.sequence_file = None
    ds_cfg.cameras = ['CAM_FRONT', 'CAM_BACK']
    for t in ds_cfg.pipeline:
        if t['type'] == 'LoadMultiViewImageFromFiles':
            t['num_views'] = 2
        if t['type'] == 'ShelfOccImageAug':
            t['final_dim'] = (32, 64)


def test_configs_exist():
    names = [osp.basename(c) for c in CONFIGS]
    assert any('tiny' in n and 'synth' in n for n in names)
    assert any('r50' in n and 'shelfocc-nus_occ3d-nus' in n for n in names)


@pytest.mark.parametrize('path', CONFIGS, ids=osp.basename)
def test_config_builds(path, tiny_root, plugin):
    from mmdet3d.registry import DATASETS, MODELS
    from mmengine.config import Config
    cfg = Config.fromfile(path)
    assert cfg.custom_imports['imports'] == ['shelfocc.mm']
    for split in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        ds_cfg = cfg[split].dataset
        _retarget(ds_cfg, tiny_root)
        ds = DATASETS.build(ds_cfg)
        item = ds[0]
        assert tuple(item['inputs']['img'].shape) == (2, 3, 32, 64)
        assert tuple(item['data_samples'].gt_occ.voxel_semantics.shape) == (200, 200, 16)
        assert item['data_samples'].gt_occ.voxel_semantics.max() < len(ds.metainfo['classes'])
    if 'shelfocc-nus' in path or 'shelfocc-synth' in path:
        # trains on pseudo-labels, validates on GT
        assert 'shelfocc' in cfg.train_dataloader.dataset.data_prefix['occ']
        assert cfg.val_dataloader.dataset.data_prefix['occ'].split('_')[0] == 'gts'
    model_cfg = cfg.model.copy()
    model_cfg.img_backbone.init_cfg = None          # no weight download in tests
    model = MODELS.build(model_cfg)
    assert sum(p.numel() for p in model.parameters()) > 0


def test_waymo_config_trains_and_predicts_its_labels(tiny_root, plugin):
    """The retargeted config's head, losses and data agree on 16 labels: the losses (class weights of 16,
    SCAL's free index 15) run on the Waymo-id targets and are finite, and the head predicts 16 labels."""
    import torch
    from mmdet3d.registry import DATASETS, MODELS
    from mmengine.config import Config
    from mmengine.dataset import pseudo_collate
    cfg = Config.fromfile(osp.join(REPO, 'configs', 'shelfocc',
                                   'lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth-waymo_synth-waymo.py'))
    _retarget(cfg.train_dataloader.dataset, tiny_root)
    ds = DATASETS.build(cfg.train_dataloader.dataset)
    assert ds.metainfo['class_list'] == 'occ3d-waymo'
    model_cfg = cfg.model.copy()
    model_cfg.img_backbone.init_cfg = None
    torch.manual_seed(0)
    model = MODELS.build(model_cfg)
    batch = model.data_preprocessor(pseudo_collate([ds[0]]), training=True)
    losses = model(**batch, mode='loss')
    assert all(torch.isfinite(v) for v in losses.values())
    model.eval()
    with torch.no_grad():
        out = model(**model.data_preprocessor(pseudo_collate([ds[1]])), mode='predict')
    assert tuple(out[0].pred_occ.semantics.shape) == (200, 200, 16)
    assert model.occ_head.num_classes == len(ds.metainfo['classes']) == 16


@pytest.mark.parametrize('path', CONFIGS, ids=osp.basename)
def test_hooks_restate_no_label_root(path):
    """Retargeting is one knob: no shipped hook repeats a label root that data_prefix.occ sets."""
    from mmengine.config import Config
    cfg = Config.fromfile(path)
    types = [h['type'] for h in cfg.custom_hooks]
    assert 'ShelfOccBEVVisHook' in types and 'ShelfOccLabelQualityHook' in types
    for h in cfg.custom_hooks:
        assert 'label_root' not in h and 'gt_root' not in h, (osp.basename(path), h)


def test_retarget_config_is_one_line():
    from mmengine.config import Config
    child = Config.fromfile(osp.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r50_fpn_8xb4-24e_shelfocc-nus_occ3d-nus.py'))
    base = Config.fromfile(osp.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r50_fpn_8xb4-24e_occ3d-nus.py'))
    assert child.train_dataloader.dataset.data_prefix.occ == 'shelfocc/v1/gts'
    child.train_dataloader.dataset.data_prefix.occ = base.train_dataloader.dataset.data_prefix.occ
    assert child.to_dict() == base.to_dict()
