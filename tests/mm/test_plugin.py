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


def test_deprecated_plugin_alias_registers_the_same_modules():
    """A config written for 0.1.0 (``custom_imports=['shelfocc.plugin']``) still builds ShelfOcc modules,
    and says it is deprecated."""
    code = ('import warnings\n'
            'import shelfocc.mm\n'
            'with warnings.catch_warnings(record=True) as caught:\n'
            '    warnings.simplefilter("always")\n'
            '    import shelfocc.plugin\n'
            'print("warned:", [str(w.message) for w in caught if w.category is DeprecationWarning])\n'
            'from mmengine.config import Config\n'
            'cfg = Config(dict(custom_imports=dict(imports=["shelfocc.plugin"], allow_failed_imports=False)))\n'
            'from mmengine.utils import import_modules_from_strings\n'
            'import_modules_from_strings(**cfg.custom_imports)\n'
            'from mmdet3d.registry import DATASETS, METRICS\n'
            'assert DATASETS.get("ShelfOccDataset") is shelfocc.mm.ShelfOccDataset\n'
            'assert METRICS.get("OccupancyMetric") is shelfocc.mm.OccupancyMetric\n'
            'assert all(getattr(shelfocc.plugin, n) is getattr(shelfocc.mm, n) for n in shelfocc.mm.__all__)\n'
            'print("ok")\n')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'shelfocc.plugin is deprecated' in res.stdout and res.stdout.strip().endswith('ok')
