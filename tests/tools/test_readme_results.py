"""Every figure in the READMEs comes from a committed results file that a named command writes.

* each ``<!-- results:NAME -->`` block equals its rendering by tools/update_readmes.py from
  ``results/*.json``, and every block is backed by a results file;
* every results file records its command (an existing script), machine, date and version, and
  holds no machine-local paths;
* outside the blocks, no prose or code comment types a measured figure (timings, throughputs,
  memory, scores, speed-ups, test counts);
* the prose claims about the demo table still hold for the committed figures.

Fast: reads files only, runs nothing heavy.
"""
import importlib.util
import os
import re

import pytest

from shelfocc.results import REQUIRED_KEYS, local_paths

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _tool():
    spec = importlib.util.spec_from_file_location('update_readmes', os.path.join(REPO, 'tools', 'update_readmes.py'))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


UR = _tool()
RESULTS = UR.load_all()
FILES = UR.readme_files()


def _text(rel):
    with open(os.path.join(REPO, rel)) as f:
        return f.read()


def test_files_and_blocks_present():
    assert {'README.md', 'projects/ShelfOcc/README.md', 'benchmarks/README.md',
            'docs/label_generation.md'} <= set(FILES)
    names = {n for rel in FILES for n in UR.block_names(_text(rel))}
    assert {'demo', 'bench_engine', 'bench_raycast', 'bench_rayiou'} <= names


@pytest.mark.parametrize('rel', FILES)
def test_blocks_equal_rendering(rel):
    text = _text(rel)
    assert UR.render_text(text, RESULTS, rel) == text, (
        f'{rel} differs from the rendering of results/: run `python tools/update_readmes.py`')


@pytest.mark.parametrize('rel', FILES)
def test_blocks_backed_by_results(rel):
    text = _text(rel)
    assert text.count('<!-- results:') == text.count('<!-- /results -->') == len(UR.block_names(text))
    for name in UR.block_names(text):
        assert UR.renderer(name, RESULTS)
        source = name.split('-')[0]
        assert source in RESULTS, f'{rel}: block {name} has no results/{source}.json'


@pytest.mark.parametrize('name', sorted(RESULTS))
def test_results_file_provenance(name):
    rec = RESULTS[name]
    assert set(REQUIRED_KEYS) <= set(rec)
    assert rec['command'].startswith('python ')
    script = rec['command'].split()[1]
    assert os.path.isfile(os.path.join(REPO, script)), f'{name}: command names a missing script {script}'
    m = rec['machine']
    assert m['cpu_model'] and isinstance(m['cores'], int) and m['cores'] > 0 and m['platform']
    assert re.fullmatch(r'\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ', rec['date'])
    assert re.fullmatch(r'\d+\.\d+\.\d+\S*', rec['version'])
    assert not local_paths(rec), f'{name}: machine-local paths {local_paths(rec)[:3]}'
    for needle in ('/tmp/', '/home/', '/root/', '/work/'):
        assert needle not in str(rec), f'{name}: holds a machine-local path ({needle})'


# Figures that claim a measurement, wherever they are typed outside a results block.
NUM = r'(?<![\w.])~?\d+(?:[.,]\d+)?'
CELL = r'\s*\**~?\d+\.\d+\**\s*\|'      # a table cell holding a decimal figure
FIGURES = [
    ('time', re.compile(NUM + r'(?:\s*(?:-|to)\s*\d+(?:\.\d+)?)?\s*(?:ms|s|sec|seconds?|min|minutes?|h|hours?)\b'
                        r'(?![-/])')),
    ('min s', re.compile(r'\d+\s*min\s*\d+\s*s\b')),
    ('throughput', re.compile(NUM + r'\s*[kMG]?\s*(?:voxel\s+)?(?:rays|steps|frames|images|it)\s*/\s*(?:s|CPU-s)\b')),
    ('memory', re.compile(NUM + r'\s*(?:[kKMG]i?B|bytes)\b')),
    ('speed-up', re.compile(NUM + r'\s*x\b(?!\s*\d)(?!\s*[\w`(])')),
    ('score', re.compile(r'\b(?:m?IoU\w*|mRayIoU|RayIoU\S*|loss)\b[^.\n|]{0,25}?\d+\.\d+')),
    ('score', re.compile(r'\d+\.\d+\s*(?:/\s*\d+\.\d+\s*)?(?:m?IoU|mRayIoU|RayIoU)')),
    ('percent', re.compile(r'\d+\.\d+\s*%')),
    ('percent', re.compile(r'\d+\s*%\s+of\b')),
    ('comparison', re.compile(r'\d+(?:\.\d+)?\s+vs\.?\s+\d+(?:\.\d+)?|\d+\.\d+\s*(?:->|/)\s*\d+\.\d+')),
    ('table of figures', re.compile(r'^\|(?:[^|\n]*\|)*' + CELL + r'(?:[^|\n]*\|)*' + CELL)),
    ('tests', re.compile(r'\b\d+\s+tests?\b|\btests?\b[^.\n]{0,10}\bin\s+\d')),
    ('measured', re.compile(r'\b[Mm]easured\s+(?:on|at|in)?\s*\d')),
    ('load', re.compile(r'load average\s*~?\d')),
]
# Typed figures that are not our measurements (citations of the paper).
ALLOWED = ('the paper reports',)


def _outside_blocks(text):
    return UR.BLOCK.sub(lambda m: '\n' * m.group(0).count('\n'), text)


@pytest.mark.parametrize('rel', FILES)
def test_no_typed_figures(rel):
    bad = []
    for i, line in enumerate(_outside_blocks(_text(rel)).splitlines(), 1):
        if any(a in line for a in ALLOWED):
            continue
        for kind, pat in FIGURES:
            m = pat.search(line)
            if m:
                bad.append(f'{rel}:{i}: {kind} {m.group(0)!r} in: {line.strip()[:100]}')
    assert not bad, 'figures typed outside a results block:\n' + '\n'.join(bad)


def test_figure_patterns_catch_typed_results():
    typed = ['1 min 34 s in all', 'the loss fell from 7.80 to 2.54', '13.4 vs 40.0 mIoU15',
             '263 tests in 111.9 s', 'car IoU 36.1 -> 32.1', '14 x, also 14 x by wall clock',
             '(4.7 GiB)', '294 M voxel steps/s', 'about 15 to 35 minutes', 'share of 19.6 % -> 17.6 %',
             'Measured 2026-12-13 on', 'load average ~2.8', 'at the price of 65 % of its dynamic voxels',
             'scored 13.42 mIoU15 / 47.73 IoU against the labels\' 39.95 / 53.56', '(terrain 64.2 vs 54.6',
             '| full | **38.89** | **38.16** | 54.26 |']
    for s in typed:
        assert any(p.search(s) for _, p in FIGURES), s
    fine = ['0.4 m voxels', '200 x 200 x 16', '6 x 256x704', 'Python 3.9+', 'torch 2.13.0', '10 m/s, 2 Hz',
            'default 0.5: 1600x900 -> 800x450', '`--max-sweeps 10`', 'range `[-40, -40, -1, 40, 40, 5.4]` m',
            '`dynamic.min_points` (2)', 'mIoU over the 15 classes', '`priority_min_share` (20 %) of the voxel',
            'mmdet3d 0.17 - 1.0rc', 'scale 0.3267, about 2 px cropped', '| `token` | identifiers |']
    for s in fine:
        assert not any(p.search(s) for _, p in FIGURES), s


def test_demo_prose_claims_hold():
    """The root README describes the demo table in words; the committed figures must agree."""
    v = RESULTS['demo']['data']['variants']
    iou = {k: r['occ3d']['geo_iou'] for k, r in v.items()}
    iou15 = {k: r['occ3d']['iou_15'] for k, r in v.items()}
    dyn = {k: r['dynamic_in_free'] for k, r in v.items()}
    assert iou['full'] > iou['no_temporal']                                   # temporal aggregation
    assert dyn['no_dynamic'] > dyn['full']                                    # dynamic handling
    assert iou15['no_dynamic']['car'] < iou15['full']['car']
    assert iou15['no_dynamic']['pedestrian'] < iou15['full']['pedestrian']
    assert min(iou, key=iou.get) == 'no_conf_filter'                          # confidence filter
    for c in ('sidewalk', 'terrain'):                                        # tolerance band
        assert iou15['literal_rule'][c] < iou15['full'][c]
    assert max(dyn, key=dyn.get) == 'naive'
    assert RESULTS['demo']['data']['verdict'].startswith('full configuration beats')


def test_train_demo_prose_claims_hold():
    """Both READMEs say the tiny model does not beat its labels, except on large ground classes."""
    if 'train_demo' not in RESULTS:
        pytest.skip('no results/train_demo.json (the READMEs then show no training figures)')
    scores = RESULTS['train_demo']['data']['scores']
    lab, mod = scores['ShelfOcc labels']['occ3d'], scores['tiny model']['occ3d']
    assert mod['miou_15'] < lab['miou_15'] and mod['geo_iou'] < lab['geo_iou']
    better = {c for c, v in mod['iou'].items() if v > lab['iou'][c]}
    assert better <= {'driveable_surface', 'terrain', 'other_flat', 'sidewalk'}, better
    losses = RESULTS['train_demo']['data']['losses']
    assert losses[-1][2] < losses[0][2]
