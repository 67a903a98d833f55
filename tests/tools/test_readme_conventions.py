"""The README's table of published systems names each number's convention and our key for it."""
import os
import re

import numpy as np

from shelfocc.core.metrics import miou17_sum_over_15, occ3d_scores

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HEAD = '| method | mIoU | IoU | mIoU convention | compare with our | source |'
# The baseline rows of the 15-class tables are their authors' 17-class numbers x 17/15; GaussianFlowOcc
# and ShelfOcc report the true 15-class mIoU (docs: conventions, section 3).
RESCALED = {'SelfOcc', 'OccNeRF', 'GaussianOcc', 'GaussTR', 'EasyOcc'}


def _rows():
    lines = open(os.path.join(REPO, 'README.md')).read().splitlines()
    start = lines.index(HEAD) + 2
    rows = []
    for line in lines[start:]:
        if not line.startswith('|'):
            break
        rows.append([c.strip() for c in line.strip('|').split('|')])
    return rows


def test_every_row_names_its_convention_and_key():
    rows = _rows()
    assert {r[0] for r in rows} >= RESCALED | {'GaussianFlowOcc', 'ShelfOcc + STCOcc'}
    keys = set(occ3d_scores(np.zeros((18, 18), dtype=np.int64)))
    for method, miou, _iou, convention, ours, source in rows:
        key = ours.strip('`')
        assert key in keys, (method, key)
        assert source.startswith('the paper reports'), method
        if method in RESCALED:
            assert '17-class' in convention and 'x 17/15' in convention and key == 'miou_17_sum_over_15'
        else:
            assert convention == '15 classes, GT others/other_flat removed' and key == 'miou_15', method
        # a quoted 17-class number converts to the row's figure
        m = re.search(r'\((\d+\.\d+)\)', convention)
        if m:
            assert round(100 * miou17_sum_over_15(float(m.group(1)) / 100), 2) == float(miou)
