"""Registered datasets and transforms of the ShelfOcc plugin."""
from .shelfocc_dataset import ShelfOccDataset
from .transforms import (LoadShelfOccDepth, LoadShelfOccLabels, PackShelfOccInputs, ShelfOccImageAug,
                         ShelfOccVisibilityMask)

__all__ = ['ShelfOccDataset', 'LoadShelfOccLabels', 'LoadShelfOccDepth', 'ShelfOccVisibilityMask', 'ShelfOccImageAug',
           'PackShelfOccInputs']
