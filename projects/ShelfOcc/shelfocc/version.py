"""Single source of truth for the ShelfOcc version and the mm-stack ranges it supports."""

__version__ = '0.1.0'

#: Version ranges of the OpenMMLab stack the plugin is tested with (checked in ``shelfocc.mm``).
MMCV_RANGE = ('2.0.0rc4', '2.2.0')
MMDET_RANGE = ('3.0.0', '3.4.0')
MMDET3D_RANGE = ('1.1.0', '1.5.0')
MMENGINE_RANGE = ('0.8.0', '1.0.0')
