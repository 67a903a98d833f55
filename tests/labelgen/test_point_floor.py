"""The per-frame dynamic point floor is a count at ``inputs.point_floor_reference_px`` pixels per image; it grows
with the square root of the pixel count on larger maps, smaller maps keep it (``InputConfig.point_floor``), and
the static floor stays a count."""
import numpy as np
import pytest

from shelfocc.labelgen.ablations import VARIANTS
from shelfocc.labelgen.config import build_config, config_hash, merge_overrides
from shelfocc.labelgen.labeler import SceneLabeler, ViewPoints


def test_floor_by_hand():
    inputs = build_config().inputs
    assert inputs.point_floor_reference_px == 225 * 400
    assert inputs.point_floor(2, [(225, 400)] * 6) == 2        # the reference: the count itself
    assert inputs.point_floor(2, [(450, 800)] * 6) == 4        # 4x the pixels: sqrt(4) = 2x the count
    assert inputs.point_floor(4, [(900, 1600)]) == 16          # 16x the pixels: 4x
    assert inputs.point_floor(2, [(112, 200)]) == 2            # smaller maps keep the count
    assert inputs.point_floor(3, [(300, 533)]) == 4            # 1.78x the pixels: 3 * 1.33 = 4.0
    assert inputs.point_floor(1, [(900, 1600)]) == 1           # no floor stays none
    assert inputs.point_floor(0, [(900, 1600)]) == 0
    assert inputs.point_floor(2, []) == 2
    # the mean pixel count of the images: (90,000 + 4 x 90,000) / 2 = 2.5 x the reference
    assert inputs.point_floor(4, [(225, 400), (450, 800)]) == round(4 * 2.5 ** 0.5)
    inputs.point_floor_reference_px = 0
    assert inputs.point_floor(2, [(900, 1600)]) == 2


def test_floor_scaling_in_the_hash():
    """The scaling is part of the labels' hash where the dynamic floor applies; where it does not (the naive
    baseline, no_dynamic) and at 0 it leaves the hash as it was before the option existed."""
    default = build_config()
    off = build_config(None, {'inputs': {'point_floor_reference_px': 0}})
    assert config_hash(default) != config_hash(off)
    for name in ('naive', 'no_dynamic'):
        over = VARIANTS[name][1]
        assert config_hash(build_config(None, over)) == config_hash(
            build_config(None, merge_overrides(over, {'inputs': {'point_floor_reference_px': 0}})))
    with pytest.raises(ValueError, match='point_floor_reference_px'):
        build_config(None, {'inputs': {'point_floor_reference_px': -1}})


def _views(counts, hw):
    """One dynamic-class view holding ``counts[i]`` points at the centre of voxel ``i`` of a row along x."""
    pts = np.concatenate([np.tile([[0.2 + 0.4 * i, 0.2, 0.2]], (n, 1)) for i, n in enumerate(counts)])
    n = len(pts)
    return [ViewPoints(origin=np.zeros(3), points=pts.astype(np.float32), labels=np.full(n, 4, np.uint8),
                       dynamic=np.ones(n, bool), strided=np.zeros(n, bool), carve=np.zeros((0, 3), np.float32),
                       carve_strided=np.zeros(0, bool), band=np.zeros(n, np.float32),
                       cam2img=np.eye(3), cam2global=np.eye(4), hw=hw)]


@pytest.mark.parametrize('hw, kept', [((112, 200), [2, 3, 4]), ((225, 400), [2, 3, 4]), ((450, 800), [4]),
                                      ((900, 1600), [])])
def test_dynamic_floor_follows_the_map_size(hw, kept):
    """Voxels holding 1, 2, 3 and 4 points of one frame: the default floor of 2 keeps those of 2 and more on
    225 x 400 maps and smaller ones, of 4 and more on 450 x 800 maps (floor 4) and none on 900 x 1600 maps
    (floor 8)."""
    lab = SceneLabeler(build_config(), '.', '.')
    counts = [1, 2, 3, 4]
    pts, labels, _ = lab.dynamic_points(None, _views(counts, hw), np.eye(4))
    voxel = np.floor(pts[:, 0] / 0.4).astype(int)
    got = [counts[v] for v in np.unique(voxel)]
    assert got == kept
    assert len(pts) == sum(kept) and (labels == 4).all()


def test_ground_floor_hash_validation_and_classes():
    """``conf_filter.ground_min_points``: None (the single floor, as before the option) leaves it out of the hashed
    configuration, so the labels of such configurations (0.1.0's, the literal rule) keep their hashes; a value is
    hashed, validated, and is the floor of the ground classes only (``ground.classes``)."""
    from shelfocc.core.classes import OCC3D_NUSCENES
    from shelfocc.labelgen.ablations import RELEASE_0_1_0
    from shelfocc.labelgen.config import hashed_dict
    default = build_config()
    single = build_config(None, {'conf_filter': {'ground_min_points': None}})
    assert 'ground_min_points' not in hashed_dict(single)['conf_filter']
    assert 'ground_min_points' not in hashed_dict(build_config(None, RELEASE_0_1_0))['conf_filter']
    assert default.conf_filter.ground_min_points == 2
    one = build_config(None, {'conf_filter': {'ground_min_points': 1}})
    assert len({config_hash(c) for c in (default, single, one)}) == 3
    for bad in (-1, 1.5, True, '2'):
        with pytest.raises(ValueError, match='ground_min_points'):
            build_config(None, {'conf_filter': {'ground_min_points': bad}})
    floor = SceneLabeler(one, '.', '.').point_floor
    ground = set(OCC3D_NUSCENES.ids(one.ground.classes))
    assert {int(c) for c in np.flatnonzero(floor == 1)} == ground and len(ground) == 4
    assert (np.delete(floor, sorted(ground)) == one.conf_filter.min_points).all()
    assert (SceneLabeler(single, '.', '.').point_floor == single.conf_filter.min_points).all()
