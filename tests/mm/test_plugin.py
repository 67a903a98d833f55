"""The plugin boundary: `import shelfocc` stays mm-free; `shelfocc.mm` checks the versions."""
import subprocess
import sys

import pytest

from tests._deps import require

require('mmdet3d')


def test_import_shelfocc_imports_no_mm_package():
    code = ('import sys, shelfocc, shelfocc.fileio, shelfocc.core.metrics, shelfocc.core.rayiou; '
            'bad = [m for m in sys.modules if m.split(".")[0] in '
            '("mmcv", "mmdet", "mmdet3d", "mmengine")]; print(bad); assert not bad')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def test_version_check(plugin, monkeypatch):
    plugin.check_mm_versions()                        # the installed stack is in range
    monkeypatch.setattr(plugin, 'MMDET3D_RANGE', ('9.0.0', '10.0.0'))
    with pytest.raises(ImportError, match=r'mmdet3d>=9.0.0,<10.0.0; found 1\.'):
        plugin.check_mm_versions()


def test_registered_names_are_unique_and_present(plugin):
    from mmdet3d.registry import DATASETS, HOOKS, METRICS, MODELS, TRANSFORMS
    for reg, names in ((DATASETS, ['ShelfOccDataset']),
                       (TRANSFORMS, ['LoadShelfOccLabels', 'LoadShelfOccDepth',
                                     'ShelfOccVisibilityMask', 'ShelfOccImageAug',
                                     'PackShelfOccInputs']),
                       (MODELS, ['ShelfOccNet', 'ShelfOccLSSViewTransform', 'ShelfOccBEVEncoder',
                                 'ShelfOccChannelToHeightHead', 'ShelfOccCrossEntropyLoss',
                                 'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss']),
                       (METRICS, ['OccupancyMetric', 'RayIoUMetric']),
                       (HOOKS, ['ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook',
                                'ShelfOccSavePredictionsHook'])):
        for n in names:
            assert reg.get(n) is not None and reg.get(n).__module__.startswith('shelfocc.'), n
