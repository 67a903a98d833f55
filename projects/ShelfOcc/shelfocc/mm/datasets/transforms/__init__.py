"""Registered pipeline transforms (``mmdet3d.registry.TRANSFORMS``)."""
from shelfocc.mm.datasets.transforms.depth import LoadShelfOccDepth
from shelfocc.mm.datasets.transforms.formatting import PackShelfOccInputs
from shelfocc.mm.datasets.transforms.image_aug import ShelfOccImageAug
from shelfocc.mm.datasets.transforms.loading import LoadShelfOccLabels
from shelfocc.mm.datasets.transforms.visibility import ShelfOccVisibilityMask

__all__ = ['LoadShelfOccLabels', 'LoadShelfOccDepth', 'ShelfOccVisibilityMask', 'ShelfOccImageAug',
           'PackShelfOccInputs']
