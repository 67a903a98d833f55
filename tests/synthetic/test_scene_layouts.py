"""Per-scene layouts of one synthetic root (``SyntheticConfig.scene_layouts``): scene ``i`` is drawn
exactly as a one-scene root of the master config with ``scene_layouts[i]`` applied would draw it."""
import dataclasses
import os

import numpy as np
import pytest

from shelfocc import fileio as sio
from shelfocc.synthetic import INFO_STEM, SyntheticConfig, generate
from shelfocc.synthetic.scene import SyntheticScene

TINY = dict(num_frames=2, cameras=('CAM_FRONT',), image_hw=(40, 64), map_hw=(40, 64), lidar_azimuths=300,
            val_every=1)
LAYOUTS = (dict(seed=3), dict(seed=4, straight_len=40.0, turn_radius=35.0, turn_deg=-75.0, num_moving_cars=12))


def test_scene_config_applies_the_scene_overrides_only():
    cfg = SyntheticConfig(num_scenes=2, scene_layouts=LAYOUTS, **TINY)
    for i, over in enumerate(LAYOUTS):
        sc = cfg.scene_config(i)
        assert sc.scene_layouts == ()
        for f in dataclasses.fields(SyntheticConfig):
            want = over.get(f.name, getattr(cfg, f.name)) if f.name != 'scene_layouts' else ()
            assert getattr(sc, f.name) == want, f.name
    plain = SyntheticConfig(**TINY)
    assert plain.scene_config(0) is plain and 'scene_layouts' not in plain.to_dict()
    assert list(cfg.to_dict()['scene_layouts']) == [dict(d) for d in LAYOUTS]


def test_scene_layouts_draw_each_scene_from_its_own_fields():
    cfg = SyntheticConfig(num_scenes=2, scene_layouts=LAYOUTS, **TINY)
    for i, over in enumerate(LAYOUTS):
        # the same scene index drawn from a config that has the fields directly
        direct = SyntheticScene(dataclasses.replace(SyntheticConfig(num_scenes=2, **TINY), **over), i)
        got = SyntheticScene(cfg.scene_config(i), i)
        np.testing.assert_array_equal(got.static, direct.static)
        np.testing.assert_array_equal(got.ego_pose(1.0), direct.ego_pose(1.0))
    a, b = (SyntheticScene(cfg.scene_config(i), i) for i in range(2))
    assert a.static.shape != b.static.shape or not np.array_equal(a.static, b.static)


def test_generated_root_uses_the_scene_layouts(tmp_path):
    cfg = SyntheticConfig(num_scenes=2, scene_layouts=LAYOUTS, **TINY)
    generate(cfg, str(tmp_path), progress=False)
    infos = sio.load_pickle(os.path.join(tmp_path, 'infos', f'{INFO_STEM}.pkl'))['data_list']
    for i in range(2):
        scene = SyntheticScene(cfg.scene_config(i), i)
        frame = [d for d in infos if d['scene_name'] == f'synth-{i:04d}'][1]
        np.testing.assert_allclose(frame['ego2global'], scene.ego_pose(0.5))


@pytest.mark.parametrize('kw, match', [
    (dict(num_scenes=3, scene_layouts=LAYOUTS), 'scene_layouts has 2 entries for 3 scenes'),
    (dict(num_scenes=2, scene_layouts=(dict(seed=1), dict(map_hw=(8, 8)))), r"scene_layouts\[1\]: keys \['map_hw'\]"),
])
def test_bad_scene_layouts_are_named(kw, match):
    with pytest.raises((KeyError, ValueError), match=match):
        SyntheticConfig(**TINY, **kw)
