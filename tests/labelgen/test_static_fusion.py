"""The ``conf_filter.static_fusion`` option: raycount (the paper's filter, default) or tsdf."""
import pytest

from shelfocc.core.classes import FREE
from shelfocc.labelgen.ablations import RELEASE_0_1_0
from shelfocc.labelgen.config import build_config, config_hash, merge_overrides

from . import toy_scene as ts
from .test_engine import _false_positive_rate, _ground_recall, _outliers, _run, _truth


def test_static_fusion_option_is_hashed_and_checked():
    default = build_config()
    assert default.conf_filter.static_fusion == 'raycount'
    tsdf = build_config(None, {'conf_filter': {'static_fusion': 'tsdf'}})
    assert config_hash(tsdf) != config_hash(default)
    assert config_hash(build_config(None, {'conf_filter': {'static_fusion': 'tsdf', 'tsdf_sigmas': 3.0}})) \
        != config_hash(tsdf)
    with pytest.raises(ValueError, match='static_fusion'):
        build_config(None, {'conf_filter': {'static_fusion': 'octomap'}})


def test_tsdf_static_scene_matches_geometry(tmp_path):
    labs = _run(tmp_path, 'tsdf', {'conf_filter': {'static_fusion': 'tsdf'}})
    for f, lab in enumerate(labs):
        sem = lab['semantics']
        truth = _truth(f)
        occ = sem != FREE
        ok = (truth['road'] & (sem == ts.ROAD)) | (truth['wall'] & (sem == ts.WALL))
        assert ok[occ].mean() > 0.98, f'frame {f}: precision {ok[occ].mean():.3f}'
        assert (sem[truth['wall']] == ts.WALL).sum() > 100
    # grazing rays on the road: the SDF along the surface normal keeps the road (the raycount
    # filter's band keeps 0.58 of it out to 34 m, where the toy's pixel rows are sparse)
    assert _ground_recall(labs[0]['semantics']) > 0.95
    assert _ground_recall(labs[0]['semantics'], 34) > 0.5


def test_tsdf_removes_floating_outliers(tmp_path):
    # 5 % of the pixels pulled towards the camera (30-80 % of their depth), as for the raycount filter
    tsdf = _false_positive_rate(_run(tmp_path, 'tsdf_out', {'conf_filter': {'static_fusion': 'tsdf'}},
                                     corrupt=_outliers))
    nofilt = _false_positive_rate(_run(tmp_path, 'nofilt', {'conf_filter': {'enabled': False}}, corrupt=_outliers))
    assert tsdf < nofilt / 3, (tsdf, nofilt)


#: 0.1.0's default configuration, written out by hand: what changed by default since, back as it was
V010 = {'calibration': {'depth_scale': False}, 'ground': {'snap': False},
        'conf_filter': {'front_test': False, 'subvoxel_div': 0, 'min_points': 4, 'ground_min_points': None},
        'depth_edges': {'side': 'both'},
        'dynamic': {'erode_px': 1, 'ray_evidence': False, 'ray_evidence_subvoxel': False, 'pass_ratio': 3.0},
        'inputs': {'point_floor_reference_px': 0}}


def test_regression_0_1_0_hash_unchanged():
    """Label folders written by 0.1.0 stay valid for 0.1.0's computation: options added since (the
    static fusion and its tsdf parameters, the calibration while off) leave its hash as 0.1.0 computed it
    (commit 34755eb's ``config_hash(build_config(None))``); tsdf parameters count only when the fusion is
    tsdf. The default changed with the calibration and the ground prior, and so did its hash (new labels,
    a new folder)."""
    assert config_hash(build_config(None, V010)) == '901fb170ef86'
    assert config_hash(build_config(None, RELEASE_0_1_0)) == '901fb170ef86'   # the library's own copy
    tsdf3 = merge_overrides(V010, {'conf_filter': {'tsdf_sigmas': 3.0, 'subvoxel_dilate': 2}})
    assert config_hash(build_config(None, tsdf3)) == '901fb170ef86'
    assert config_hash(build_config(None)) != '901fb170ef86'
