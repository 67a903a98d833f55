"""The embedded synthetic default: a procedural nuScenes-like driving sequence.

A flat world with a curved road (driveable surface with lane markings, raised sidewalks, terrain
strips), buildings, trees, bushes, poles, a fence, barriers, traffic cones, parked and moving cars,
a bus, a truck, a cyclist and walking pedestrians, seen by a nuScenes-like 6-camera rig from an
ego car driving at ~7 m/s through a turn, 2 Hz keyframes. Images, perfect and simulated
foundation-model depth/semantic caches and Occ3D GT all come from one set of analytic solids
(numba ray casting and voxel sampling). Entry point: :func:`generate` (CLI:
``tools/make_synthetic.py``).
"""
from shelfocc.synthetic.config import FMConfig, SyntheticConfig, config_from_dict, load_config
from shelfocc.synthetic.fm import corrupt_depth, corrupt_semantics, simulate_fm
from shelfocc.synthetic.generator import GENERATOR_VERSION, INFO_STEM, build_frame_info, generate, resimulate_fm
from shelfocc.synthetic.scene import SyntheticScene
from shelfocc.synthetic.views import SceneSnapshot

__all__ = ['FMConfig', 'SyntheticConfig', 'config_from_dict', 'load_config', 'corrupt_depth',
           'corrupt_semantics', 'simulate_fm', 'GENERATOR_VERSION', 'INFO_STEM', 'build_frame_info',
           'generate', 'resimulate_fm', 'SyntheticScene', 'SceneSnapshot']
