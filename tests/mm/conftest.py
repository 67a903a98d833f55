"""A tiny ShelfOcc dataset root for the mm plugin tests (built once per session in a tmp folder).

Layout (the synthetic generator's and the label engine's): ``<root>/samples/CAM_*/*.jpg`` (48 x 80
images), ``<root>/infos/tiny_infos.pkl`` (v2 infos: 2 scenes x 3 frames, 2 cameras),
``<root>/gts/<scene>/<token>/labels.npz`` (a ground slab at z index 2 and a few random boxes,
random-but-valid masks) and a second label root ``<root>/shelfocc/gts`` (the same labels with a
few voxels changed), as a pseudo-label set would be.
"""
from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

# no module-level require('mmdet3d') here: every test module of tests/mm calls it, and a skip raised
# while pytest loads a conftest given on the command line aborts the run instead of skipping
CAMS = ('CAM_FRONT', 'CAM_BACK')
IMG_HW = (48, 80)


def _rot_z(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def _cam2ego_matrix(yaw: float, height: float = 1.6) -> np.ndarray:
    """OpenCV camera looking along ego direction ``yaw`` (x forward, y left, z up)."""
    # camera axes in ego: z_cam = forward, x_cam = right (-y_ego), y_cam = down (-z_ego)
    base = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = _rot_z(yaw) @ base
    m[:3, 3] = [1.0, 0.0, height]
    return m


def make_labels(rng, shape=(200, 200, 16)):
    sem = np.full(shape, 17, dtype=np.uint8)
    sem[:, :, 2] = 11
    for _ in range(6):
        x, y = rng.integers(10, shape[0] - 10, size=2)
        c = rng.choice([1, 4, 9, 15, 16])
        sem[x:x + 5, y:y + 4, 3:3 + rng.integers(2, 8)] = c
    mask_lidar = (rng.random(shape) < 0.6).astype(np.uint8)
    mask_camera = (mask_lidar & (rng.random(shape) < 0.7)).astype(np.uint8)
    return sem, mask_camera, mask_lidar


@pytest.fixture(scope='session')
def tiny_root(tmp_path_factory):
    import cv2

    from shelfocc.fileio import save_depth, save_labels
    root = tmp_path_factory.mktemp('shelfocc_tiny')
    rng = np.random.default_rng(0)
    k = np.array([[60.0, 0, 40.0], [0, 60.0, 24.0], [0, 0, 1]])
    data_list = []
    for s in range(2):
        scene = f'scene-{s:04d}'
        for f in range(3):
            token = f'tok{s}{f}'
            ts = 1_000_000 * (10 * s + f)
            ego2global = np.eye(4)
            ego2global[:3, :3] = _rot_z(0.1 * f)
            ego2global[:3, 3] = [5.0 * f, 2.0 * s, 0.0]
            images = {}
            for cam, yaw in zip(CAMS, (0.0, np.pi)):
                rel = f'samples/{cam}/{scene}__{cam}__{ts}.jpg'
                os.makedirs(root / 'samples' / cam, exist_ok=True)
                img = rng.integers(0, 255, size=(*IMG_HW, 3), dtype=np.uint8)
                cv2.imwrite(str(root / rel), img)
                depth = np.full((IMG_HW[0] // 2, IMG_HW[1] // 2), 10.0, np.float32)
                depth[15, 30] = 5.0               # one near pixel
                depth[:2] = 0.0                   # invalid rows (sky)
                save_depth(str(root / 'depth' / 'sim' / rel.replace('.jpg', '.npz')), depth)
                cam_e2g = ego2global.copy()
                cam_e2g[0, 3] += 0.05
                images[cam] = dict(img_path=rel, cam2img=k.tolist(), cam2ego=_cam2ego_matrix(yaw),
                                   ego2global=cam_e2g, height=IMG_HW[0], width=IMG_HW[1],
                                   timestamp=ts)
            sem, mc, ml = make_labels(rng)
            save_labels(str(root / 'gts' / scene / token / 'labels.npz'), sem, mc, ml)
            pseudo = sem.copy()
            pseudo[:20, :, 2] = 13
            save_labels(str(root / 'shelfocc' / 'gts' / scene / token / 'labels.npz'), pseudo, mc,
                        ml)
            lidar2ego = np.eye(4)
            lidar2ego[:3, 3] = [0.9, 0.0, 1.8]
            data_list.append(dict(
                token=token, sample_idx=len(data_list), scene_name=scene, timestamp=ts,
                ego2global=ego2global, images=images, occ_path=f'gts/{scene}/{token}',
                lidar_points=dict(lidar2ego=lidar2ego), prev='', next=''))
    os.makedirs(root / 'infos', exist_ok=True)
    # frames out of time order in the file: the dataset must sort them
    order = [2, 0, 1, 5, 3, 4]
    infos = dict(metainfo=dict(dataset='tiny', version='test'), data_list=[data_list[i] for i in order])
    with open(root / 'infos' / 'tiny_infos.pkl', 'wb') as fh:
        pickle.dump(infos, fh)
    return root


@pytest.fixture(scope='session')
def plugin():
    from mmdet3d.utils import register_all_modules

    import shelfocc.mm as plugin
    register_all_modules(init_default_scope=True)
    return plugin


@pytest.fixture(scope='session')
def cam2ego_matrix():
    """``f(yaw, height) -> (4, 4)`` cam2ego of an OpenCV camera looking along ego yaw."""
    return _cam2ego_matrix
