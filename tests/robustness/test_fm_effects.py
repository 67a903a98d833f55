"""Every simulated-FM corruption changes the labels the engine builds from the caches."""
import os

import numpy as np
import pytest

from shelfocc import fileio as sio
from shelfocc.synthetic import SyntheticConfig, generate

CFG = SyntheticConfig(num_frames=2, cameras=('CAM_FRONT', 'CAM_FRONT_LEFT'), image_hw=(120, 200),
                      map_hw=(60, 100), lidar_azimuths=900, simulate_fm=False)


@pytest.fixture(scope='module')
def ablation(tmp_path_factory):
    from shelfocc.robustness.fm_ablation import fm_ablation
    root = str(tmp_path_factory.mktemp('root'))
    generate(CFG, root, progress=False)
    work = str(tmp_path_factory.mktemp('abl'))
    return root, work, fm_ablation(root, work)


def test_off_variant_is_the_perfect_model(ablation):
    root, work, _ = ablation
    infos = sio.load_pickle(os.path.join(root, 'infos', 'shelfocc_synthetic_infos.pkl'))['data_list']
    for ci in infos[0]['images'].values():
        stem = os.path.splitext(ci['img_path'])[0]
        a, _ = sio.load_depth(os.path.join(root, 'depth', 'gt', stem + '.npz'))
        b, _ = sio.load_depth(os.path.join(work, 'off', 'depth', stem + '.npz'))
        np.testing.assert_array_equal(a, b)


def test_every_corruption_changes_the_labels(ablation):
    _, _, res = ablation
    base = np.asarray(res['off']['confusion'])
    assert base.sum() > 0
    for name, r in res.items():
        if name == 'off':
            continue
        conf = np.asarray(r['confusion'])
        assert conf.sum() == base.sum()  # same GT voxels scored
        assert (conf != base).any(), f'{name} left the labels unchanged'
    # everything at once is clearly worse than the perfect model
    assert res['all']['occ3d']['miou_15'] < res['off']['occ3d']['miou_15'] - 0.05
