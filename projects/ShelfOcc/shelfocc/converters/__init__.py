"""Dataset converters: raw datasets -> ShelfOcc info files (the label engine's input)."""
from shelfocc.converters.nuscenes_converter import (
    CAMERAS,
    NuScenesConverterConfig,
    NuScenesInfoBuilder,
    build_infos,
    create_nuscenes_infos,
    pose_matrix,
    quaternion_to_matrix,
)
from shelfocc.converters.nuscenes_tables import TableReader, load_tables

__all__ = ['CAMERAS', 'NuScenesConverterConfig', 'NuScenesInfoBuilder', 'TableReader', 'build_infos',
           'create_nuscenes_infos', 'load_tables', 'pose_matrix', 'quaternion_to_matrix']
