"""Registered datasets and transforms of the ShelfOcc plugin."""
from shelfocc.mm.datasets.shelfocc_dataset import ShelfOccDataset
from shelfocc.mm.datasets.transforms import (
    LoadShelfOccDepth,
    LoadShelfOccLabels,
    PackShelfOccInputs,
    ShelfOccImageAug,
    ShelfOccVisibilityMask,
)

__all__ = ['ShelfOccDataset', 'LoadShelfOccLabels', 'LoadShelfOccDepth', 'ShelfOccVisibilityMask', 'ShelfOccImageAug',
           'PackShelfOccInputs']
