"""``conf_filter.band_from_noise``: the ray-count filter's band from the scene's own measured noise."""
import zlib

import numpy as np
import pytest

from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.config import build_config, config_hash
from shelfocc.labelgen.labeler import SceneLabeler

from . import toy_scene as ts

OPT = {'conf_filter': {'band_from_noise': True}}


def _noisy(sigma):
    def corrupt(f, cam, depth, sem):
        rng = np.random.default_rng(zlib.crc32(f'{f}/{cam}/{sigma}'.encode()))  # stable across processes
        return (depth * (1 + sigma * rng.standard_normal(depth.shape))).astype(np.float32), sem
    return corrupt


def _first_stats(root, overrides):
    info = ts.make_scene(str(root), corrupt=_noisy(float(root.name.split('_')[1])))
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(root)).values()))
    labeler = SceneLabeler(build_config(None, overrides), str(root / 'depth'), str(root / 'sem'))
    return next(labeler.label_scene(frames))[2]


def test_band_grows_with_the_measured_noise(tmp_path):
    st = {s: _first_stats(tmp_path / f'n_{s}', OPT) for s in (0.01, 0.05)}
    lo, hi = st[0.01], st[0.05]
    assert lo['band_noise_voxels'] > 50 and hi['band_noise_voxels'] > 50
    # the estimate follows the simulated noise and the band follows the estimate (band_sigmas = 2)
    assert 0.005 < lo['band_sigma_rel'] < 0.02, lo
    assert 0.03 < hi['band_sigma_rel'] < 0.07, hi
    assert hi['band_rel'] > 2 * lo['band_rel']
    assert lo['band_rel'] == pytest.approx(2 * lo['band_sigma_rel'], abs=1e-4)
    three = _first_stats(tmp_path / 'n_0.05', {'conf_filter': {'band_from_noise': True, 'band_sigmas': 3.0}})
    assert three['band_rel'] == pytest.approx(1.5 * hi['band_rel'], rel=1e-3)
    # off (the default) the stats carry no estimate
    assert 'band_sigma_rel' not in _first_stats(tmp_path / 'n_0.01', {})


def test_band_from_noise_is_hashed_only_off_its_defaults():
    default = config_hash(build_config(None))
    # band_sigmas / grazing_sigmas do nothing without band_from_noise: the default hash stays
    assert config_hash(build_config(None, {'conf_filter': {'band_sigmas': 3.0}})) == default
    assert config_hash(build_config(None, {'conf_filter': {'grazing_sigmas': 2.0}})) == default
    on = config_hash(build_config(None, OPT))
    assert on != default
    on3 = config_hash(build_config(None, {'conf_filter': {'band_from_noise': True, 'band_sigmas': 3.0}}))
    assert on3 not in (on, default)
    g = config_hash(build_config(None, {'conf_filter': {'band_from_noise': True, 'grazing_sigmas': 2.0}}))
    assert g not in (on, on3, default)
    # the pilot's stride counts once the pilot runs
    assert config_hash(build_config(None, {'conf_filter': {'band_from_noise': True, 'tsdf_pilot_stride': 4}})) != on
    with pytest.raises(ValueError, match='band_sigmas'):
        build_config(None, {'conf_filter': {'band_sigmas': 0.0}})
