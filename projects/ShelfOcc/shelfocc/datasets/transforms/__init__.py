"""Registered pipeline transforms (``mmdet3d.registry.TRANSFORMS``)."""
from .depth import LoadShelfOccDepth
from .formatting import PackShelfOccInputs
from .image_aug import ShelfOccImageAug
from .loading import LoadShelfOccLabels
from .visibility import ShelfOccVisibilityMask

__all__ = ['LoadShelfOccLabels', 'LoadShelfOccDepth', 'ShelfOccVisibilityMask', 'ShelfOccImageAug', 'PackShelfOccInputs']
