"""Depth adapters: tiny random Depth Anything, and the MapAnything call contract with a fake module.

The fake MapAnything checks what the adapter hands it against the published call signature
(views of img / intrinsics / camera_poses / is_metric_scale; preprocess_inputs; infer with
memory_efficient_inference) and renders an analytic scene (ground plane and a wall) at the
preprocessed resolution with the preprocessed intrinsics; the adapter must map that back to the
cache grid so that it matches the same scene rendered directly at the cache resolution.
"""
import sys
import types

import numpy as np
import pytest

from shelfocc.core.geometry import check_rigid, pixel_rays, scale_intrinsics
from tests._deps import require

torch = require('torch')

K = np.array([[1266.0, 0, 816.0], [0, 1266.0, 491.0], [0, 0, 1]])


def test_mono_depth_tiny(tiny_models, monkeypatch):
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    from transformers import AutoImageProcessor, AutoModelForDepthEstimation

    from shelfocc.foundation import build_depth_estimator
    from shelfocc.foundation.resample import resize_nearest
    est = build_depth_estimator('depth-anything', tiny_models['depth_anything'], device='cpu', max_depth=50.0)
    imgs = [(np.random.default_rng(i).random((90, 160, 3)) * 255).astype(np.uint8) for i in range(3)]
    depth, conf = est.predict(imgs, np.stack([K] * 3), np.stack([np.eye(4)] * 3), (45, 80))
    assert depth.shape == (3, 45, 80) and depth.dtype == np.float32 and conf is None
    # reference: the model called directly, our nearest resize, depths > max_depth invalid
    proc = AutoImageProcessor.from_pretrained(tiny_models['depth_anything'])
    model = AutoModelForDepthEstimation.from_pretrained(tiny_models['depth_anything']).eval()
    with torch.no_grad():
        raw = model(**proc(images=imgs, return_tensors='pt')).predicted_depth.numpy()
    for i in range(3):
        ref = resize_nearest(raw[i], (45, 80))
        ref = np.where(ref <= 50.0, ref, 0)
        np.testing.assert_allclose(depth[i], ref, rtol=1e-5)


def test_mono_depth_refuses_relative(tiny_models, tmp_path):
    from transformers import AutoModelForDepthEstimation

    from shelfocc.foundation import build_depth_estimator
    m = AutoModelForDepthEstimation.from_pretrained(tiny_models['depth_anything'])
    m.config.depth_estimation_type = 'relative'
    m.save_pretrained(tmp_path)
    import shutil
    shutil.copy(f'{tiny_models["depth_anything"]}/preprocessor_config.json', tmp_path)
    with pytest.raises(ValueError, match='metric'):
        build_depth_estimator('depth-anything', str(tmp_path), device='cpu')


# ---------------------------------------------------------------------------- MapAnything
def scene_depth(cam2img, cam2world, hw):
    """Analytic z-depth: ground plane z_world = 0 and a wall x_world = 12 m (0 = no hit)."""
    rays = pixel_rays(cam2img, *hw) @ cam2world[:3, :3].T        # world directions, z_cam = 1
    o = cam2world[:3, 3]
    with np.errstate(divide='ignore', invalid='ignore'):
        t_ground = -o[2] / rays[..., 2]
        t_wall = (12.0 - o[0]) / rays[..., 0]
    t = np.where(t_ground > 0, t_ground, np.inf)
    t = np.minimum(t, np.where(t_wall > 0, t_wall, np.inf))
    return np.where(np.isfinite(t) & (t < 80), t, 0)          # t is the z-depth (ray z_cam = 1)


class FakeMapAnything:
    """Stands in for mapanything.models.MapAnything; asserts the inputs follow the published API."""

    loaded = []

    def __init__(self, name):
        self.name = name
        self.infer_calls = []

    @classmethod
    def from_pretrained(cls, name):
        cls.loaded.append(name)
        return cls(name)

    def to(self, device):
        return self

    def eval(self):
        return self

    def infer(self, views, memory_efficient_inference=False, **kw):
        assert memory_efficient_inference is True and kw.get('amp_dtype') == 'bf16'
        self.infer_calls.append(len(views))
        poses = [v['camera_poses'][0].numpy().astype(np.float64) for v in views]
        assert np.allclose(poses[0], np.eye(4), atol=1e-5)          # re-centred on view 0
        ref2world = FakeMapAnything.ref2world
        out = []
        for v, p in zip(views, poses):
            k = v['intrinsics'][0].numpy().astype(np.float64)
            h, w = v['true_shape'][0].tolist()
            d = scene_depth(k, ref2world @ p, (h, w)).astype(np.float32)
            out.append({'depth_z': torch.from_numpy(d)[None, ..., None], 'conf': torch.full((1, h, w), 2.0),
                        'mask': torch.from_numpy(d > 0)[None, ..., None],
                        'pts3d': torch.zeros(1, h, w, 3)})
        return out


def fake_preprocess_inputs(views):
    """Resize to height 294 and centre-crop to width 518 (MapAnything's nuScenes behaviour)."""
    out = []
    for v in views:
        assert set(v) >= {'img', 'intrinsics', 'camera_poses', 'is_metric_scale'}
        img = v['img']
        assert img.dtype == torch.uint8 and img.ndim == 3 and img.shape[2] == 3
        assert v['intrinsics'].shape == (3, 3) and v['camera_poses'].shape == (4, 4)
        check_rigid(v['camera_poses'].numpy(), 'camera_poses', tol=1e-4)
        assert bool(v['is_metric_scale'].item()) is True
        h, w = img.shape[:2]
        s = 294 / h
        crop = (w * s - 518) / 2
        k = scale_intrinsics(v['intrinsics'].numpy(), s, s)
        k[0, 2] -= crop
        out.append({'img': torch.zeros(1, 3, 294, 518), 'intrinsics': torch.from_numpy(k[None].astype(np.float32)),
                    'camera_poses': v['camera_poses'][None], 'is_metric_scale': v['is_metric_scale'],
                    'true_shape': torch.tensor([[294, 518]])})
    return out


@pytest.fixture
def fake_mapanything(monkeypatch):
    pkg = types.ModuleType('mapanything')
    models = types.ModuleType('mapanything.models')
    utils = types.ModuleType('mapanything.utils')
    image = types.ModuleType('mapanything.utils.image')
    models.MapAnything = FakeMapAnything
    image.preprocess_inputs = fake_preprocess_inputs
    for name, mod in [('mapanything', pkg), ('mapanything.models', models), ('mapanything.utils', utils),
                      ('mapanything.utils.image', image)]:
        monkeypatch.setitem(sys.modules, name, mod)
    FakeMapAnything.loaded = []
    return FakeMapAnything


def _cams(n):
    """n OpenCV cameras 1.5 m above the ground looking along +x, at global offsets far from 0."""
    base = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]], float)  # cam2ego
    out = []
    for i in range(n):
        yaw = np.deg2rad(10 * i - 10)
        ego2global = np.eye(4)
        ego2global[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        ego2global[:3, 3] = [1.0 * i, 0.3 * i, 0]
        out.append(ego2global @ base)
    offset = np.eye(4)
    offset[:3, 3] = [1000.0, 2000.0, 0]
    return [offset @ c for c in out], offset


def test_mapanything_contract_and_geometry(fake_mapanything):
    from shelfocc.foundation import build_depth_estimator
    est = build_depth_estimator('mapanything', 'facebook/map-anything-apache', device='cpu', window=3)
    assert fake_mapanything.loaded == ['facebook/map-anything-apache'] and est.window == 3
    cams, offset = _cams(3)
    fake_mapanything.ref2world = np.linalg.inv(offset) @ cams[0]   # fake renders in the unshifted world
    imgs = [np.zeros((900, 1600, 3), np.uint8)] * 3
    out_hw = (450, 800)
    depth, conf = est.predict(imgs, np.stack([K] * 3), np.stack(cams), out_hw)
    assert depth.shape == (3, 450, 800) and conf.shape == (3, 450, 800)
    k_map = scale_intrinsics(K, 0.5, 0.5)
    for i in range(3):
        ref = scene_depth(k_map, np.linalg.inv(offset) @ cams[i], out_hw)
        both = (ref > 0) & (depth[i] > 0)
        assert both.mean() > 0.4
        rel = np.abs(depth[i][both] - ref[both]) / ref[both]
        # nearest sampling of a 518x294 map: most pixels agree closely; a wrong scale or cx shift
        # of even a few pixels would move the horizon/wall edge and blow up these statistics
        assert np.median(rel) < 0.01 and np.percentile(rel, 90) < 0.05
        # cropped-away columns (about 3.6 cache px per side) are invalid
        assert (depth[i][:, :3] == 0).all() and (depth[i][:, -3:] == 0).all()
        assert (conf[i][:, 10:-10] == 2.0).all()
    assert est.describe()['weights_licence'] == 'Apache-2.0'


def test_mapanything_missing_package(monkeypatch):
    monkeypatch.setitem(sys.modules, 'mapanything', None)
    from shelfocc.foundation.mapanything import import_mapanything
    with pytest.raises(ImportError, match='git clone'):
        import_mapanything()
