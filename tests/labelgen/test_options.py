"""shelfocc.runs.options: engine settings checked key by key, against the field types."""
import glob
import os

import pytest

from shelfocc.labelgen.config import build_config, parse_cfg_options, read_config_file
from shelfocc.runs.options import check_engine_values, engine_config_from

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.mark.parametrize('path', sorted(glob.glob(os.path.join(REPO, 'configs', 'labelgen', '*.py'))),
                         ids=os.path.basename)
def test_shipped_engine_configs_pass_and_build_the_same(path):
    check_engine_values(read_config_file(path), where=path)
    assert engine_config_from(path).to_dict() == build_config(path).to_dict()


def test_full_configuration_file_spells_out_the_defaults():
    """configs/labelgen/shelfocc_nus.py says it is the defaults, key by key: it is (a changed default must
    change the file, and a user reading it reads what runs)."""
    path = os.path.join(REPO, 'configs', 'labelgen', 'shelfocc_nus.py')
    assert set(read_config_file(path)) == set(build_config(None).to_dict())
    assert build_config(path).to_dict() == build_config(None).to_dict()


@pytest.mark.parametrize('opt', ['conf_filter.min_points=3', 'conf_filter.band_rel=1',       # int for a float
                                 'conf_filter.grazing_sigmas=None', 'conf_filter.grazing_sigmas=1.5',
                                 'voting.priority=["car"]', 'pc_range=[-40,-40,-1,40,40,5.4]', 'temporal=false',
                                 'voting.class_weights={"car": 2.0}', 'mask_lidar=observed',
                                 'conf_filter.ground_min_points=None', 'conf_filter.ground_min_points=1'])
def test_valid_values_pass(opt):
    check_engine_values(parse_cfg_options([opt]))


@pytest.mark.parametrize('opt,message', [
    ('conf_filter.min_points=abc', "conf_filter.min_points must be an integer, got 'abc' (str)"),
    ('conf_filter.min_points=2.5', 'conf_filter.min_points must be an integer, got 2.5 (float)'),
    ('conf_filter.min_points=true', 'conf_filter.min_points must be an integer, got True (bool)'),
    ('conf_filter.grazing_sigmas=x', "conf_filter.grazing_sigmas must be a number or None, got 'x' (str)"),
    ('conf_filter.ground_min_points=1.5', 'conf_filter.ground_min_points must be an integer or None, got 1.5 (float)'),
    ('voting.priority=car', "voting.priority must be a list, got 'car' (str)"),
    ('voting=1', 'voting is a section ('),
])
def test_wrong_types_name_key_and_type(opt, message):
    with pytest.raises(ValueError) as e:
        check_engine_values(parse_cfg_options([opt]))
    assert str(e.value).startswith(f'--cfg-options: {message}')
