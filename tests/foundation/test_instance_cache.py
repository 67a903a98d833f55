"""The semantic cache stage writes a segmenter's instance map beside each class map, first (the class map
marks an image done on resume), and the label engine reads it back."""
import os

import numpy as np

from shelfocc.core.classes import IGNORE
from shelfocc.fileio import load_instances, load_semantics
from shelfocc.fileio.paths import INSTANCE_EXT, SEMANTIC_EXT, cache_path
from shelfocc.foundation import CacheConfig, image_records, write_semantic_cache
from shelfocc.foundation.base import SegmentationResult

from .test_caches import root  # noqa: F401  (the fixture: 2 scenes x 3 frames x 2 cameras of 40x30 JPEGs)


class InstanceStub:
    """Two masks per image: the left half (id 1, class 4) and the right half (id 2, class 10); a 255 top row."""

    def __init__(self, with_instances=True):
        self.with_instances = with_instances
        self.calls = 0

    def segment(self, image, out_hw):
        self.calls += 1
        h, w = out_hw
        lab = np.full(out_hw, 4, np.uint8)
        lab[:, w // 2:] = 10
        inst = np.where(np.arange(w)[None, :] < w // 2, 1, 2).repeat(h, 0).astype(np.uint16)
        lab[0], inst[0] = IGNORE, 0
        return SegmentationResult(lab, np.ones(out_hw, np.float32), np.zeros((2, 4)), np.ones(2), np.array([4, 10]),
                                  instances=inst if self.with_instances else None)

    def describe(self):
        return {'kind': 'instance-stub'}


def test_instance_maps_beside_class_maps(root, tmp_path):  # noqa: F811
    data_root, infos = root
    recs = image_records(infos, data_root)
    out = str(tmp_path / 'sem')
    counts = write_semantic_cache(recs, InstanceStub(), CacheConfig(data_root, out, map_size=(20, 16), progress=False))
    assert counts['done'] == len(recs) == 12
    for r in recs:
        sem = load_semantics(cache_path(out, r.rel, SEMANTIC_EXT))
        inst = load_instances(cache_path(out, r.rel, INSTANCE_EXT), shape=sem.shape)
        assert inst.dtype == np.uint16
        assert (inst[sem == IGNORE] == 0).all()
        for i in (1, 2):                        # one class per instance, as the masks were drawn
            assert len(np.unique(sem[inst == i])) == 1


def test_a_crash_between_the_writes_is_redone_on_resume(root, tmp_path, monkeypatch):  # noqa: F811
    """A run that dies between the two writes leaves an instance map without its class map (the instance map
    is written first); the resume redoes that image and skips those whose class map exists."""
    import shelfocc.foundation.caches as caches
    data_root, infos = root
    recs = image_records(infos, data_root)
    out = str(tmp_path / 'sem')
    cfg = CacheConfig(data_root, out, map_size=(20, 16), progress=False)
    real_save = caches.save_semantics
    n = {'calls': 0}

    def dying_save(path, sem):
        n['calls'] += 1
        if n['calls'] == 12:                    # the last image: killed after its instance map
            raise OSError(f'{path}: simulated crash')
        real_save(path, sem)
    monkeypatch.setattr(caches, 'save_semantics', dying_save)
    try:
        write_semantic_cache(recs, InstanceStub(), cfg)
    except OSError:
        pass
    monkeypatch.setattr(caches, 'save_semantics', real_save)
    done = [r for r in recs if os.path.isfile(cache_path(out, r.rel, SEMANTIC_EXT))]
    assert len(done) == 11
    lost = next(r for r in recs if r not in done)
    assert os.path.isfile(cache_path(out, lost.rel, INSTANCE_EXT))   # written before the class map
    stub = InstanceStub()
    counts = write_semantic_cache(recs, stub, cfg)
    assert stub.calls == 1 and counts['done'] == 1 and counts['skipped'] == 11
    assert os.path.isfile(cache_path(out, lost.rel, SEMANTIC_EXT))


def test_segmenter_without_instances_writes_none(root, tmp_path):  # noqa: F811
    data_root, infos = root
    recs = image_records(infos, data_root)
    out = str(tmp_path / 'sem')
    write_semantic_cache(recs, InstanceStub(with_instances=False), CacheConfig(data_root, out, map_size=(20, 16),
                                                                                progress=False))
    assert not any(os.path.exists(cache_path(out, r.rel, INSTANCE_EXT)) for r in recs)
