"""Instance maps of the synthetic default: the perfect map from the renderer, and the simulated segmenter's
instance errors (missed, split and merged masks) on hand-made maps."""
import dataclasses
import glob
import os

import numpy as np
import pytest

from shelfocc.core.classes import IGNORE
from shelfocc.fileio import load_instances, load_semantics
from shelfocc.synthetic.config import FMConfig
from shelfocc.synthetic.fm import corrupt_instances
from shelfocc.synthetic.generator import generate
from shelfocc.synthetic.profiles import layout_config


def _same_partition(a, b):
    pairs = set(zip(a.ravel().tolist(), b.ravel().tolist()))
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


@pytest.fixture(scope='module')
def root(tmp_path_factory):
    d = str(tmp_path_factory.mktemp('synth_inst'))
    cfg = layout_config('default', num_frames=2, map_hw=(90, 160), image_hw=(180, 320), simulate_fm=True)
    cfg.fm = dataclasses.replace(cfg.fm, inst_merge=0.3, inst_split=0.3, inst_miss=0.3)
    generate(cfg, d, progress=False)
    return d


def test_perfect_instance_maps(root):
    files = sorted(glob.glob(os.path.join(root, 'semantics', 'gt', 'samples', '*', '*.inst.png')))
    assert len(files) == 12  # 2 frames x 6 cameras, beside every class map
    n_obj = 0
    for f in files:
        inst = load_instances(f)
        sem = load_semantics(f.replace('.inst.png', '.png'))
        assert inst.dtype == np.uint16 and inst.shape == sem.shape
        assert (inst[sem == IGNORE] == 0).all()
        ids = np.unique(inst[inst > 0])
        assert ids.tolist() == list(range(1, len(ids) + 1))     # numbered 1..K per image
        for i in ids:                                           # one solid, one class
            assert len(np.unique(sem[inst == i])) == 1
        n_obj += int(((sem <= 10) & (inst > 0)).any())
    assert n_obj > 0


def test_simulated_instance_maps_beside_simulated_semantics(root):
    files = sorted(glob.glob(os.path.join(root, 'semantics', 'sim', 'samples', '*', '*.inst.png')))
    assert len(files) == 12
    for f in files:
        inst = load_instances(f)
        sem = load_semantics(f.replace('.inst.png', '.png'))
        assert inst.shape == sem.shape and (inst[sem == IGNORE] == 0).all()


def _two_cars():
    """Two touching 10x10 objects (ids 3 and 7) and a lone one (id 9) on a background of id 0."""
    inst = np.zeros((30, 40), np.uint16)
    inst[5:15, 5:15] = 3
    inst[5:15, 15:25] = 7
    inst[20:28, 30:38] = 9
    sem = np.where(inst > 0, 4, 11).astype(np.uint8)
    return inst, sem


def test_corrupt_instances_off_keeps_the_partition():
    inst, sem = _two_cars()
    sem[0, :] = IGNORE
    out = corrupt_instances(inst, sem, FMConfig(bleed_px=0), np.random.default_rng(0))
    assert _same_partition(out, inst)
    assert sorted(np.unique(out).tolist()) == [0, 1, 2, 3]


def test_corrupt_instances_miss_split_merge():
    inst, sem = _two_cars()
    rng = np.random.default_rng(0)
    assert (corrupt_instances(inst, sem, FMConfig(bleed_px=0, inst_miss=1.0), rng) == 0).all()
    split = corrupt_instances(inst, sem, FMConfig(bleed_px=0, inst_split=1.0, small_object_px=20), rng)
    for box in (np.s_[5:15, 5:15], np.s_[5:15, 15:25], np.s_[20:28, 30:38]):
        assert len(np.unique(split[box])) == 2                  # every object in two parts
    assert (split[inst == 0] == 0).all()
    merged = corrupt_instances(inst, sem, FMConfig(bleed_px=0, inst_merge=1.0), rng)
    assert len(np.unique(merged[5:15, 5:25])) == 1              # the touching pair under one id
    assert merged[22, 32] not in (0, merged[6, 6])              # the lone object keeps its own


def test_corrupt_instances_bleeding_follows_the_class_map():
    """Background pixels the simulated segmenter labelled as an object (bleeding) take that object's id."""
    inst, sem = _two_cars()
    sem_sim = sem.copy()
    sem_sim[20:28, 28:30] = 4                                   # 2 px bled to the left of the lone object
    out = corrupt_instances(inst, sem_sim, FMConfig(bleed_px=2), np.random.default_rng(0))
    assert (out[20:28, 28:30] == out[22, 32]).all() and out[22, 32] > 0
