"""The ShelfOcc mmdetection3d 1.x plugin, and the only subpackage that imports the mm stack.

Importing it registers every ShelfOcc module.

Configs name it in ``custom_imports``::

    custom_imports = dict(imports=['shelfocc.mm'], allow_failed_imports=False)

It checks the installed OpenMMLab versions against the ranges in :mod:`shelfocc.version` first, so a
mismatched stack fails here with one clear message rather than deep inside a registry build.
Registered names (all in ``mmdet3d.registry``):

* DATASETS: ``ShelfOccDataset``
* TRANSFORMS: ``LoadShelfOccLabels``, ``LoadShelfOccDepth``, ``ShelfOccVisibilityMask``, ``ShelfOccImageAug``,
  ``PackShelfOccInputs``
* MODELS: ``ShelfOccNet``, ``ShelfOccLSSViewTransform``, ``ShelfOccBEVEncoder``,
  ``ShelfOccChannelToHeightHead``, ``ShelfOccCrossEntropyLoss``, ``ShelfOccSceneClassAffinityLoss``,
  ``ShelfOccLovaszLoss``
* METRICS: ``OccupancyMetric``, ``RayIoUMetric``
* HOOKS: ``ShelfOccBEVVisHook``, ``ShelfOccLabelQualityHook``, ``ShelfOccSavePredictionsHook``
"""
from __future__ import annotations

from shelfocc.version import MMCV_RANGE, MMDET3D_RANGE, MMDET_RANGE, MMENGINE_RANGE


def _parse(v: str):
    from packaging.version import parse
    return parse(v)


def check_mm_versions() -> None:
    """Raise ``ImportError`` naming the package when an installed mm package is outside its range."""
    import mmcv
    import mmdet
    import mmdet3d
    import mmengine
    for mod, (lo, hi) in ((mmcv, MMCV_RANGE), (mmdet, MMDET_RANGE), (mmdet3d, MMDET3D_RANGE),
                          (mmengine, MMENGINE_RANGE)):
        v = _parse(mod.__version__)
        if not (_parse(lo) <= v < _parse(hi)):
            raise ImportError(f'shelfocc.mm needs {mod.__name__}>={lo},<{hi}; '
                              f'found {mod.__version__}')


check_mm_versions()

from shelfocc.mm import datasets, engine, evaluation, models  # noqa: E402,F401  (registration)
from shelfocc.mm.datasets import (  # noqa: E402
    LoadShelfOccDepth,
    LoadShelfOccLabels,
    PackShelfOccInputs,
    ShelfOccDataset,
    ShelfOccImageAug,
    ShelfOccVisibilityMask,
)
from shelfocc.mm.engine import ShelfOccBEVVisHook, ShelfOccLabelQualityHook, ShelfOccSavePredictionsHook  # noqa: E402
from shelfocc.mm.evaluation import OccupancyMetric, RayIoUMetric  # noqa: E402
from shelfocc.mm.models import (  # noqa: E402
    ShelfOccBEVEncoder,
    ShelfOccChannelToHeightHead,
    ShelfOccCrossEntropyLoss,
    ShelfOccLovaszLoss,
    ShelfOccLSSViewTransform,
    ShelfOccNet,
    ShelfOccSceneClassAffinityLoss,
)

__all__ = [
    'check_mm_versions', 'ShelfOccDataset', 'LoadShelfOccLabels', 'LoadShelfOccDepth', 'ShelfOccVisibilityMask',
    'ShelfOccImageAug', 'PackShelfOccInputs', 'ShelfOccNet', 'ShelfOccLSSViewTransform',
    'ShelfOccBEVEncoder', 'ShelfOccChannelToHeightHead', 'ShelfOccCrossEntropyLoss',
    'ShelfOccSceneClassAffinityLoss', 'ShelfOccLovaszLoss', 'OccupancyMetric', 'RayIoUMetric',
    'ShelfOccBEVVisHook', 'ShelfOccLabelQualityHook', 'ShelfOccSavePredictionsHook',
]
