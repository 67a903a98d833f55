"""A resumed pipeline run does not trust damaged cache files: each stage's status entry keeps the size
and CRC-32 of the files it wrote, the plan checks them (and the files' structure), and the stage makes
the damaged ones again, identical to the first run."""
import glob
import os

import numpy as np

from shelfocc.foundation.base import SegmentationResult
from shelfocc.runs import PipelineConfig, read_status, run_pipeline
from shelfocc.runs.plan import build_plan
from shelfocc.runs.stages import STAGE_FUNCS, cache_stage

INFO = 'infos/shelfocc_synthetic_infos.pkl'
SCENE = 'synth-0001'


class StubModels:
    """Deterministic stand-ins for the foundation models (functions of the image only); counts calls."""

    def __init__(self):
        self.calls = {'semantics': 0, 'depth': 0}
        self.segmenter, self.depth = self, self
        self.window = 1

    def segment(self, image, out_hw):
        self.calls['semantics'] += 1
        lab = np.full(out_hw, int(image.mean()) % 17, np.uint8)
        lab[:, ::3] = int(image[0, 0, 1]) % 17
        return SegmentationResult(lab, np.ones(out_hw, np.float32), np.zeros((0, 4)), np.zeros(0), np.zeros(0))

    def predict(self, images, cam2img, cam2world, out_hw):
        self.calls['depth'] += 1
        d = np.stack([np.full(out_hw, 1.0 + im.mean() / 10, np.float32) for im in images])
        return d, np.ones_like(d)

    def describe(self):
        return {'kind': 'stub'}


def _stages(models):
    return dict(STAGE_FUNCS, semantics=lambda p, s, m: cache_stage(p, s, models, 'semantics'),
                depth=lambda p, s, m: cache_stage(p, s, models, 'depth'))


def test_damaged_caches_are_found_and_made_again(synth_root, tmp_path):
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(tmp_path),
                         semantic_root=str(tmp_path / 'sem'), depth_root=str(tmp_path / 'dep'),
                         stages=('semantics', 'depth'), progress=False)
    models = StubModels()
    assert run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))['failed'] == {}
    n = models.calls['semantics']
    assert n == models.calls['depth'] > 1
    entry = read_status(str(tmp_path), SCENE)['stages']
    pngs = sorted(glob.glob(str(tmp_path / 'sem' / '**' / '*.png'), recursive=True))
    npzs = sorted(glob.glob(str(tmp_path / 'dep' / '**' / '*.npz'), recursive=True))
    assert len(entry['semantics']['files']) == len(pngs) == n and len(entry['depth']['files']) == len(npzs) == n
    good = {p: open(p, 'rb').read() for p in (pngs[0], npzs[-1])}
    # a flipped bit inside the PNG keeps its structure (only the recorded CRC-32 tells); the npz is cut short
    flipped = bytearray(good[pngs[0]])
    flipped[len(flipped) // 2] ^= 0x04
    with open(pngs[0], 'wb') as f:
        f.write(bytes(flipped))
    with open(npzs[-1], 'wb') as f:
        f.write(good[npzs[-1]][:len(good[npzs[-1]]) // 2])
    plan = build_plan(cfg, [SCENE])
    assert plan.complete[SCENE] == frozenset()
    assert run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))['failed'] == {}
    assert models.calls == {'semantics': n + 1, 'depth': n + 1}          # one image each made again
    for p, data in good.items():
        assert open(p, 'rb').read() == data, p
    assert build_plan(cfg, [SCENE]).complete[SCENE] == {'semantics', 'depth'}
    run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))
    assert models.calls == {'semantics': n + 1, 'depth': n + 1}          # whole and trusted: skipped
    assert read_status(str(tmp_path), SCENE)['stages']['depth']['state'] == 'skipped'
    assert read_status(str(tmp_path), SCENE)['stages']['depth']['files'] == entry['depth']['files']


class InstanceStubModels(StubModels):
    """The stub segmenter with an instance map: two masks split at the image's middle column."""

    def segment(self, image, out_hw):
        res = super().segment(image, out_hw)
        inst = np.ones(out_hw, np.uint16)
        inst[:, out_hw[1] // 2:] = 2
        return SegmentationResult(res.labels, res.scores, res.boxes, res.box_scores, res.box_classes, instances=inst)


def test_a_damaged_instance_map_is_made_again_with_its_class_map(synth_root, tmp_path):
    """Instance maps are recorded beside the class maps; a bit flip in one (its PNG still whole) is found by
    its CRC-32, and the image is segmented again (its class map removed with it: the class map marks it
    done), both files identical to the first run; a lost instance map the run wrote is damage too."""
    cfg = PipelineConfig(data_root=synth_root, info_file=os.path.join(synth_root, INFO), work_dir=str(tmp_path),
                         semantic_root=str(tmp_path / 'sem'), depth_root=str(tmp_path / 'dep'),
                         stages=('semantics',), progress=False)
    models = InstanceStubModels()
    assert run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))['failed'] == {}
    n = models.calls['semantics']
    insts = sorted(glob.glob(str(tmp_path / 'sem' / '**' / '*.inst.png'), recursive=True))
    files = read_status(str(tmp_path), SCENE)['stages']['semantics']['files']
    assert len(insts) == n and len(files) == 2 * n
    cls = insts[0][:-len('.inst.png')] + '.png'
    good = {p: open(p, 'rb').read() for p in (insts[0], cls)}
    flipped = bytearray(good[insts[0]])
    flipped[len(flipped) // 2] ^= 0x10
    with open(insts[0], 'wb') as f:
        f.write(bytes(flipped))
    assert build_plan(cfg, [SCENE]).complete[SCENE] == frozenset()
    assert run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))['failed'] == {}
    assert models.calls['semantics'] == n + 1
    for p, data in good.items():
        assert open(p, 'rb').read() == data, p
    os.remove(insts[-1])                                                 # a lost instance map
    assert build_plan(cfg, [SCENE]).complete[SCENE] == frozenset()
    run_pipeline(cfg, scenes=[SCENE], stage_funcs=_stages(models))
    assert models.calls['semantics'] == n + 2 and os.path.isfile(insts[-1])
    assert build_plan(cfg, [SCENE]).complete[SCENE] == {'semantics'}
