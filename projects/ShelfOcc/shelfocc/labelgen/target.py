"""What the label engine writes: the output grid and class list (the ``target`` section) and presets.

A preset names a published label convention (:data:`PRESETS`): its grid (``pc_range``,
``voxel_size``; :data:`shelfocc.core.grid.GRID_PRESETS`), its class list
(:data:`shelfocc.core.classes.CLASS_SETS`) and the engine's class-role defaults that follow from the
list: ``dynamic.classes`` (things that move), ``ground.classes`` (the height-field prior),
``voting.priority`` (small classes that share voxels with bulk ones) and
``conf_filter.class_pass_ratio`` (thin classes rays graze past). ``build_config`` applies the preset
named by ``target.preset`` first, then the config file, then ``--cfg-options``, so any of them can
still be set. The Occ3D-Waymo role lists are the nuScenes defaults' analogues by role (pedestrian,
cyclist, two-wheelers and cones first; road and walkable are ground), not tuned on Waymo data; the
SSCBench-KITTI-360 ones likewise (person and two-wheelers first; road, parking, sidewalk,
other-ground and terrain are ground; poles, signs and fences thin). Its grid is SSCBench's, in the
LiDAR frame of KITTI-360 (origin about 1.73 m above the road): the labels are in the infos' ego frame,
so they sit in SSCBench's layers only when that ego frame is the LiDAR's.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

from shelfocc.core.classes import CLASS_SETS, FREE, OCC3D_CLASSES, ClassSet
from shelfocc.core.grid import GRID_PRESETS

if TYPE_CHECKING:
    from shelfocc.labelgen.config import EngineConfig

DEFAULT_PRESET = 'occ3d-nuscenes'


@dataclass
class TargetConfig:
    """The output class list. The output grid is ``pc_range`` / ``voxel_size`` of the engine config."""
    #: Preset whose grid, class list and class-role defaults the config starts from (:data:`PRESETS`).
    preset: str = DEFAULT_PRESET
    #: Name of every label id, free included (``class_names[i]`` is label ``i``).
    class_names: tuple = OCC3D_CLASSES
    #: Label id of free voxels.
    free: int = FREE

    def class_set(self, dynamic: tuple = ()) -> ClassSet:
        """The validated :class:`~shelfocc.core.classes.ClassSet` (``ValueError`` naming the problem)."""
        return ClassSet(self.preset, tuple(self.class_names), self.free, tuple(dynamic))


def _waymo() -> dict:
    grid, cs = GRID_PRESETS['occ3d-waymo'], CLASS_SETS['occ3d-waymo']
    return {'pc_range': grid.pc_range, 'voxel_size': grid.voxel_size,
            'target': {'preset': 'occ3d-waymo', 'class_names': cs.names, 'free': cs.free},
            'dynamic': {'classes': cs.dynamic},
            'ground': {'classes': ('road', 'walkable')},
            'voting': {'priority': ('pedestrian', 'cyclist', 'bicycle', 'motorcycle', 'construction_cone'),
                       'class_weights': {}},
            'conf_filter': {'class_pass_ratio': {'construction_cone': 10.0, 'pole': 3.0, 'sign': 3.0}}}


def _kitti360() -> dict:
    grid, cs = GRID_PRESETS['sscbench-kitti360'], CLASS_SETS['sscbench-kitti360']
    return {'pc_range': grid.pc_range, 'voxel_size': grid.voxel_size,
            'target': {'preset': 'sscbench-kitti360', 'class_names': cs.names, 'free': cs.free},
            'dynamic': {'classes': cs.dynamic},
            'ground': {'classes': ('road', 'parking', 'sidewalk', 'other-ground', 'terrain')},
            'voting': {'priority': ('person', 'bicycle', 'motorcycle', 'traffic-sign', 'pole'), 'class_weights': {}},
            'conf_filter': {'class_pass_ratio': {'pole': 3.0, 'traffic-sign': 3.0, 'fence': 3.0}}}


#: Preset name -> the engine settings it changes from the defaults (the Occ3D-nuScenes preset).
PRESETS = {DEFAULT_PRESET: {}, 'occ3d-waymo': _waymo(), 'sscbench-kitti360': _kitti360()}


def preset_of(*values: dict | None) -> str:
    """The ``target.preset`` the last of the nested override dicts that names one sets (else the default)."""
    name = DEFAULT_PRESET
    for v in values:
        target = (v or {}).get('target')
        if isinstance(target, dict) and 'preset' in target:
            name = target['preset']
    if name not in PRESETS:
        raise ValueError(f'target.preset: unknown preset {name!r}; presets: {", ".join(PRESETS)}')
    return name


def apply_preset(cfg: EngineConfig, name: str) -> None:
    """Set the fields of an engine config (a dataclass tree) that preset ``name`` changes, replacing
    whole values (a preset's dict or tuple is not merged into the default one)."""
    for key, val in PRESETS[name].items():
        if isinstance(val, dict):
            section = getattr(cfg, key)
            for sub, v in val.items():
                setattr(section, sub, copy.deepcopy(v))
        else:
            setattr(cfg, key, copy.deepcopy(val))
