"""ShelfOcc: camera-only 3D semantic occupancy pseudo-labels from off-the-shelf foundation models.

``import shelfocc`` is light (numpy, numba, OpenCV): it is all that label generation needs. The
mmdetection3d plugin (datasets, transforms, models, metrics, hooks) registers itself on
``import shelfocc.mm``, which configs name in ``custom_imports``.
"""
from shelfocc.version import __version__

__all__ = ['__version__']
