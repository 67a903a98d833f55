"""The synthetic sequence in another class list: its GT and semantic caches relabelled by a class table.

The synthetic world is built in Occ3D-nuScenes classes. :func:`relabel_root` writes the same
sequence's GT labels and simulated semantic caches with the ids of another class list
(:data:`shelfocc.core.classes.CLASS_SETS`) through a name-to-name table (:data:`CLASS_TABLES`), so the
label engine, the evaluation and training run on that list end to end::

    <root>/gts_<list>/<scene>/<token>/labels.npz           GT in the list's ids (masks unchanged)
    <root>/semantics/<source>_<list>/<same paths>.png      class maps in the list's ids

Images, infos and depth caches are shared. A list whose preset grid is not the root's
(SSCBench-KITTI-360: 0.2 m voxels, :data:`shelfocc.core.grid.GRID_PRESETS`) gets its GT made again
on that grid from the same synthetic world (:func:`~shelfocc.synthetic.generator.keyframe_labels`,
the root's ``meta.json`` config), then relabelled. The class maps are the files the label engine reads for
the infos' images (``CameraView.cache_path``); other files of a semantic cache (instance maps, its
``meta.json``) are copied as they are. The table is a reading of the class definitions, not data: a nuScenes class goes
to the class of the other list that holds it (barrier and others to general_object, manmade to
building, driveable_surface and other_flat to road, sidewalk and terrain to walkable; for
SSCBench-KITTI-360 bus, construction_vehicle and trailer to other-vehicle, barrier, traffic_cone and
others to other-object, manmade to building, other_flat to other-ground).
"""
from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Iterator

import numpy as np

from shelfocc.core.classes import CLASS_SETS, IGNORE, OCC3D_NUSCENES, ClassSet
from shelfocc.core.grid import GRID_PRESETS, OCC3D_GRID, VoxelGrid
from shelfocc.fileio import InputError, load_json, load_labels, load_semantics, save_labels, save_semantics
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.fileio.paths import SEMANTIC_EXT, find_label_files, label_path
from shelfocc.synthetic.config import config_from_dict
from shelfocc.synthetic.generator import INFO_STEM, keyframe_labels, scene_name
from shelfocc.synthetic.scene import SyntheticScene

logger = logging.getLogger(__name__)

#: Occ3D-nuScenes class name -> Occ3D-Waymo class name.
NUSCENES_TO_WAYMO = {
    'others': 'general_object', 'barrier': 'general_object', 'bicycle': 'bicycle', 'bus': 'vehicle',
    'car': 'vehicle', 'construction_vehicle': 'vehicle', 'motorcycle': 'motorcycle', 'pedestrian': 'pedestrian',
    'traffic_cone': 'construction_cone', 'trailer': 'vehicle', 'truck': 'vehicle', 'driveable_surface': 'road',
    'other_flat': 'road', 'sidewalk': 'walkable', 'terrain': 'walkable', 'manmade': 'building',
    'vegetation': 'vegetation', 'free': 'free'}
#: Occ3D-nuScenes class name -> SSCBench-KITTI-360 class name.
NUSCENES_TO_KITTI360 = {
    'others': 'other-object', 'barrier': 'other-object', 'bicycle': 'bicycle', 'bus': 'other-vehicle',
    'car': 'car', 'construction_vehicle': 'other-vehicle', 'motorcycle': 'motorcycle', 'pedestrian': 'person',
    'traffic_cone': 'other-object', 'trailer': 'other-vehicle', 'truck': 'truck', 'driveable_surface': 'road',
    'other_flat': 'other-ground', 'sidewalk': 'sidewalk', 'terrain': 'terrain', 'manmade': 'building',
    'vegetation': 'vegetation', 'free': 'empty'}
#: class list name -> its table from Occ3D-nuScenes names
CLASS_TABLES = {'occ3d-waymo': NUSCENES_TO_WAYMO, 'sscbench-kitti360': NUSCENES_TO_KITTI360}


def class_lut(table: dict, dst: ClassSet, src: ClassSet = OCC3D_NUSCENES) -> np.ndarray:
    """``(256,) uint8`` id map ``src -> dst`` from a name table (free to free, 255 stays 255).

    ``ValueError`` naming a ``src`` class the table leaves out or a target that is not a ``dst`` label,
    or a table that sends free elsewhere."""
    lut = np.full(256, IGNORE, dtype=np.uint8)
    for i, name in enumerate(src.names):
        if name not in table:
            raise ValueError(f'class table to {dst.name}: no entry for {src.name} class {name!r}')
        if table[name] not in dst.names:
            raise ValueError(f'class table to {dst.name}: {name!r} -> {table[name]!r} is not a {dst.name} label')
        lut[i] = dst.names.index(table[name])
    if lut[src.free] != dst.free:
        raise ValueError(f'class table to {dst.name}: free must map to free')
    return lut


def relabel_root(root: str, class_list: str = 'occ3d-waymo', sources: tuple | None = None) -> dict:
    """Write the GT and the semantic caches of the synthetic root ``root`` in ``class_list`` ids (see the
    module docstring); ``sources``: the semantic cache folders to relabel (default every folder under
    ``<root>/semantics`` not already a relabelled one). Returns ``{'labels': n, 'semantics': n}``."""
    if class_list not in CLASS_TABLES:
        raise InputError(f'no class table from Occ3D-nuScenes to {class_list!r} (have {", ".join(CLASS_TABLES)})')
    dst = CLASS_SETS[class_list]
    lut = class_lut(CLASS_TABLES[class_list], dst)
    suffix = f'_{class_list}'
    counts = {'labels': 0, 'semantics': 0}
    info = os.path.join(root, 'infos', f'{INFO_STEM}.pkl')
    grid = GRID_PRESETS[class_list]
    if grid == OCC3D_GRID:
        gt = find_label_files(os.path.join(root, 'gts')).items()
        labelled = ((scene, token, load_labels(path)) for (scene, token), path in gt)
    else:
        labelled = _labels_on_grid(root, info, grid)
    for scene, token, lab in labelled:
        lab['semantics'] = lut[lab['semantics']]
        save_labels(label_path(os.path.join(root, 'gts' + suffix), scene, token), **lab,
                    num_classes=dst.num_classes)
        counts['labels'] += 1
    sem_root = os.path.join(root, 'semantics')
    if sources is None:
        sources = tuple(d for d in sorted(os.listdir(sem_root)) if os.path.isdir(os.path.join(sem_root, d))
                        and not any(d.endswith(f'_{n}') for n in CLASS_SETS)) if os.path.isdir(sem_root) else ()
    cams = [c for frames in group_scenes(load_infos(info)[1], root, where=info).values() for f in frames
            for c in f.cameras]
    for src in sources:
        base = os.path.join(sem_root, src)
        if not os.path.isdir(base):
            raise InputError(f'{base}: semantic cache not found')
        class_maps = {os.path.normpath(c.cache_path(base, SEMANTIC_EXT)) for c in cams}
        for folder, _, files in os.walk(base):
            out_dir = os.path.join(sem_root, src + suffix, os.path.relpath(folder, base))
            for name in files:
                path, out = os.path.join(folder, name), os.path.join(out_dir, name)
                if os.path.normpath(path) in class_maps:
                    save_semantics(out, lut[load_semantics(path)])
                    counts['semantics'] += 1
                else:
                    os.makedirs(out_dir, exist_ok=True)
                    shutil.copyfile(path, out + '.tmp')
                    os.replace(out + '.tmp', out)
    logger.info('%s: %d label files and %d semantic maps relabelled to %s', root, counts['labels'],
                counts['semantics'], class_list)
    return counts


def _labels_on_grid(root: str, info_file: str, grid: VoxelGrid) -> Iterator[tuple[str, str, dict]]:
    """``(scene, token, GT on grid)`` of every keyframe of the root's infos, made again from its world."""
    meta_path = os.path.join(root, 'meta.json')
    try:
        cfg = config_from_dict(load_json(meta_path, 'synthetic root meta.json')['config'], meta_path)
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f'{meta_path}: no valid generator "config" ({e})') from None
    scenes = {scene_name(i): i for i in range(cfg.num_scenes)}
    built = {}
    for info in load_infos(info_file)[1]:
        si = scenes.get(info['scene_name'])
        if si is None:
            raise InputError(f'{info_file}: scene {info["scene_name"]!r} is not a scene of {meta_path}')
        if si not in built:
            built[si] = SyntheticScene(cfg.scene_config(si), si)
        yield info['scene_name'], info['token'], keyframe_labels(cfg, built[si], info, int(info['frame_idx']), grid)
