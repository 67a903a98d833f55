"""``ShelfOccDataset``: Occ3D-nuScenes-style occupancy infos on mmdet3d 1.x.

Info files are mmdet3d v2 infos (``metainfo`` + ``data_list``) where every frame also carries
``token``, ``scene_name`` and ``occ_path`` (BEVDet-lineage ``gts/<scene_name>/<token>``). Label
files are **not** read from ``occ_path``: the label root is a setting, ``data_prefix['occ']``
(relative to ``data_root`` or absolute), laid out as Occ3D, ``<occ>/<scene_name>/<token>/labels.npz``.
So one config trains on ShelfOcc pseudo-labels (``occ='shelfocc/gts'``) and validates on the official
Occ3D GT (``occ='gts'``) with the same info file.

Camera images: ``images[CAM]['img_path']`` is either a path relative to ``data_root`` +
``data_prefix['img']`` (``samples/CAM_FRONT/x.jpg``), or a bare file name, which is looked up in
``data_prefix[CAM]`` (default ``<img>/samples/<CAM>``) as in mmdet3d's nuScenes infos.

Training never reads the GT silently: the loss's mask is the ``mask_camera`` of the **training** label
set (the engine's own visibility mask; ``LoadShelfOccLabels`` reads mask and semantics from one file)
or ``ShelfOccVisibilityMask``'s, and the GT's ``mask_camera`` is for evaluation only. So a training
dataset (``test_mode=False``) whose label root is the GT that its infos' ``occ_path`` names
(``<data_root>/gts`` for nuScenes infos; the same folder reached through a symbolic link included) is
an error, unless ``train_on_gt=True`` says so (a model trained on the Occ3D GT itself; a warning is
logged). ``data_prefix['occ']`` defaults to ``'gts'``, the GT's place, so a training config that
forgets to point it at a label set fails instead of training on the GT.

Frames: the grid frame is the ego frame of the keyframe (``info['ego2global']``, LiDAR time). Each
camera gets ``cam2grid = inv(ego2global) @ cam_ego2global @ cam2ego`` when the camera carries its own
``ego2global`` (camera-time ego pose), else ``cam2ego`` (:func:`shelfocc.core.geometry.cam2grid`);
``lidar2cam`` is filled in as ``inv(cam2ego) @ lidar2ego`` where missing (it is what
``LoadMultiViewImageFromFiles`` reads). Frames are ordered within their scene by
:func:`shelfocc.core.sequences.group_by_scene`.
"""
from __future__ import annotations

import logging
import os.path as osp

import numpy as np
from mmdet3d.datasets import Det3DDataset
from mmdet3d.registry import DATASETS
from mmengine.logging import print_log

from shelfocc.core.classes import OCC3D_CLASSES, get_class_set
from shelfocc.core.geometry import cam2grid
from shelfocc.core.sequences import group_by_scene
from shelfocc.fileio import InputError
from shelfocc.fileio.infos import load_infos
from shelfocc.fileio.paths import LABELS_SUBDIR, label_path

REQUIRED_KEYS = ('token', 'scene_name', 'occ_path', 'images', 'ego2global')
REQUIRED_CAM_KEYS = ('img_path', 'cam2img', 'cam2ego')


@DATASETS.register_module()
class ShelfOccDataset(Det3DDataset):
    """Camera occupancy dataset over Occ3D-style label folders.

    Args:
        data_root: dataset root; relative prefixes and ``ann_file`` are joined to it.
        ann_file: v2 info pickle (``metainfo`` + ``data_list``).
        data_prefix: ``img`` (image prefix, default ``''``), ``occ`` (label root, default ``'gts'``),
            optionally one entry per camera name for bare image file names.
        cameras: camera names to load, in this order (default: every camera of the first frame).
        load_scene_poses: add ``scene_ego2global`` and ``scene_lidar2ego`` ``(F, 4, 4) float64``
            (the poses of all keyframes of the frame's scene, in time order; ``frame_idx`` indexes
            them) to every frame, for the RayIoU origins.
        sequence_file: info file listing **all** keyframes of the scenes (e.g. the all-frames
            file when ``ann_file`` is a split of frames of the same scenes): the scene order,
            ``prev``/``next`` and scene poses come from it. Default: ``ann_file`` itself.
        train_on_gt: allow a training dataset (``test_mode=False``) to read its labels and masks from
            the GT root its infos' ``occ_path`` names (a model supervised by the GT itself); logged as a
            warning. Without it that is an :class:`InputError`. No effect in test mode.
        filter_empty_gt: kept for the mmdet3d signature; occupancy frames are never filtered.
        class_list: the labels' class list, a preset of :data:`shelfocc.core.classes.CLASS_SETS`
            (default ``'occ3d-nuscenes'``; ``'occ3d-waymo'``): ``metainfo`` gets its ``classes`` (names
            by label id, free included), ``free_index`` and ``class_list`` (``OccupancyMetric`` scores by
            it), and every item its ``num_classes`` and ``free_index`` (``LoadShelfOccLabels`` checks the
            labels against them).

    Every item of ``data_list`` gains: ``label_path`` (str), ``scene_name``, ``token``,
    ``frame_idx`` (int, order in the scene by ``timestamp``), ``num_frames`` (frames in the scene),
    ``prev``/``next`` (tokens of the neighbouring keyframes, ``''`` at the ends, recomputed from
    the order), ``cam_names``,
    ``cam2grid`` ``(C, 4, 4) float64``, ``lidar2ego`` ``(4, 4)``, ``ego2global`` ``(4, 4)``.
    """

    METAINFO = dict(classes=OCC3D_CLASSES, free_index=17, class_list='occ3d-nuscenes')

    def __init__(self, data_root=None, ann_file='', data_prefix=None, cameras=None,
                 load_scene_poses=False, sequence_file=None, modality=None, filter_empty_gt=False,
                 train_on_gt=False, class_list='occ3d-nuscenes', **kwargs):
        self.class_set = get_class_set(class_list)
        prefix = dict(img='', occ=LABELS_SUBDIR)
        prefix.update(data_prefix or {})
        self.cameras = tuple(cameras) if cameras else None
        self.train_on_gt = bool(train_on_gt)
        self.load_scene_poses = load_scene_poses
        self.sequence_file = sequence_file
        # Det3DDataset logs a per-category table of box instances when it initialises itself; an
        # occupancy dataset has no boxes (the table is all zeros), so initialise here instead.
        lazy = kwargs.pop('lazy_init', False)
        show_ins_var = kwargs.pop('show_ins_var', False)
        super().__init__(data_root=data_root, ann_file=ann_file, data_prefix=prefix,
                         modality=modality or dict(use_camera=True, use_lidar=False),
                         filter_empty_gt=False, lazy_init=True, **kwargs)
        # after Det3DDataset's init, whose box-label mapping knows only METAINFO's class names
        self._metainfo.update(classes=self.class_set.names, free_index=self.class_set.free,
                              class_list=self.class_set.name)
        self.show_ins_var = show_ins_var
        if not lazy:
            self.full_init()

    # -- loading ---------------------------------------------------------------------------------

    def load_data_list(self) -> list[dict]:
        """Parse every frame, then add the per-scene order (``frame_idx``, ``prev``/``next``)."""
        data_list = super().load_data_list()
        frames = data_list
        if self.sequence_file:
            path = self.sequence_file
            if not osp.isabs(path) and self.data_root:
                path = osp.join(self.data_root, path)
            frames = []
            for info in load_infos(path)[1]:
                for key in ('token', 'scene_name', 'ego2global'):
                    if key not in info:
                        raise InputError(f'{path}: sample {info.get("token", "?")!r} lacks {key!r}')
                frames.append(dict(
                    token=info['token'], scene_name=info['scene_name'],
                    timestamp=info.get('timestamp', 0),
                    ego2global=self._matrix(info, info['ego2global'], (4, 4), 'ego2global'),
                    lidar2ego=self._matrix(info, info.get('lidar_points', {}).get(
                        'lidar2ego', np.eye(4)), (4, 4), 'lidar_points.lidar2ego')))
        order = {}
        for seq in group_by_scene(frames).values():
            e2g = np.stack([f['ego2global'] for f in seq])
            l2e = np.stack([f['lidar2ego'] for f in seq])
            for k, f in enumerate(seq):
                order[f['token']] = dict(
                    frame_idx=k, num_frames=len(seq),
                    prev=seq[k - 1]['token'] if k > 0 else '',
                    next=seq[k + 1]['token'] if k + 1 < len(seq) else '',
                    poses=(e2g, l2e))
        for info in data_list:
            if info['token'] not in order:
                raise InputError(f'{self.sequence_file}: no frame {info["token"]!r} of '
                                 f'{self.ann_file}')
            o = order[info['token']]
            info.update(frame_idx=o['frame_idx'], num_frames=o['num_frames'], prev=o['prev'],
                        next=o['next'])
            if self.load_scene_poses:
                info['scene_ego2global'], info['scene_lidar2ego'] = o['poses']
        if not self.test_mode:
            self.check_training_labels(data_list)
        print_log(f'ShelfOccDataset: {len(data_list)} frames in '
                  f'{len({i["scene_name"] for i in data_list})} scenes from {self.ann_file}; '
                  f'labels from {self.data_prefix["occ"]}', 'current')
        return data_list

    def gt_roots(self, data_list: list[dict]) -> dict:
        """``{real path: as written}`` of the GT label roots the infos' ``occ_path`` name
        (``<data_root>/<occ_path without scene/token>``; an ``occ_path`` starting with ``./`` or ``../``
        is also taken relative to the working directory, as BEVDet-lineage infos write it)."""
        roots = {}
        for parent in {osp.dirname(osp.dirname(str(i['occ_path']).replace('\\', '/').rstrip('/')))
                       for i in data_list}:
            cands = [osp.join(self.data_root or '', parent)]
            if parent.startswith(('./', '../')):
                cands.append(parent)
            for c in cands:
                roots.setdefault(osp.realpath(c), c)
        return roots

    def check_training_labels(self, data_list: list[dict]) -> None:
        """Refuse (or, with ``train_on_gt``, warn about) training labels read from the GT root."""
        label_root = str(self.data_prefix['occ'])
        gt = self.gt_roots(data_list).get(osp.realpath(label_root))
        if gt is None:
            return
        if not self.train_on_gt:
            raise InputError(
                f'{self.ann_file}: the training labels {label_root} are the GT that the infos\' occ_path '
                f'names ({gt}); the GT\'s mask_camera is for evaluation only. Point the training '
                f'dataset\'s data_prefix.occ at a label set (e.g. shelfocc/v1/gts, whose own '
                f'mask_camera the engine wrote), or set train_on_gt=True in it to train on the GT itself')
        print_log(f'ShelfOccDataset: TRAINING ON THE GT: the training labels and their mask_camera come '
                  f'from {label_root}, the GT root of {self.ann_file} (train_on_gt=True)', 'current',
                  level=logging.WARNING)

    def _where(self, info) -> str:
        tag = info.get('token', info.get('sample_idx', '?'))
        return f'{self.ann_file}: sample {tag!r}'

    def _matrix(self, info, value, shape, name):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise InputError(f'{self._where(info)}: {name} must be a finite {shape} matrix, '
                             f'got shape {arr.shape}')
        return arr

    def parse_data_info(self, info: dict) -> dict:
        """Check one raw info and resolve its paths and frames (see the class docstring)."""
        missing = [k for k in REQUIRED_KEYS if k not in info]
        if missing:
            raise InputError(f'{self._where(info)}: info lacks {missing} (ShelfOcc infos need '
                             f'{list(REQUIRED_KEYS)}; add scene_name/occ_path with tools/create_data.py)')
        where = self._where(info)
        occ_parts = str(info['occ_path']).replace('\\', '/').rstrip('/').split('/')
        if occ_parts[-2:] != [info['scene_name'], info['token']]:
            raise InputError(f'{where}: occ_path {info["occ_path"]!r} does not end with '
                             f'<scene_name>/<token> = {info["scene_name"]}/{info["token"]}')
        ego2global = self._matrix(info, info['ego2global'], (4, 4), 'ego2global')
        lidar2ego = self._matrix(info, info.get('lidar_points', {}).get('lidar2ego', np.eye(4)),
                                 (4, 4), 'lidar_points.lidar2ego')
        cams = self.cameras or tuple(info['images'])
        images, grids = {}, []
        for cam in cams:
            if cam not in info['images']:
                raise InputError(f'{where}: camera {cam} missing (has {sorted(info["images"])})')
            src = info['images'][cam]
            lack = [k for k in REQUIRED_CAM_KEYS if k not in src]
            if lack:
                raise InputError(f'{where}: images[{cam}] lacks {lack}')
            img = dict(src)
            rel = str(src['img_path'])
            if osp.dirname(rel):
                img['img_path'] = osp.join(self.data_prefix.get('img', ''), rel)
                img['img_rel_path'] = rel
            else:
                cam_dir = self.data_prefix.get(cam, osp.join(self.data_prefix.get('img', ''),
                                                             'samples', cam))
                img['img_path'] = osp.join(cam_dir, rel)
                img['img_rel_path'] = osp.join('samples', cam, rel)
            k = self._matrix(info, src['cam2img'], (3, 3), f'images[{cam}].cam2img')
            cam2ego = self._matrix(info, src['cam2ego'], (4, 4), f'images[{cam}].cam2ego')
            img['cam2img'] = k
            img['cam2ego'] = cam2ego
            if 'lidar2cam' not in src:
                img['lidar2cam'] = np.linalg.inv(cam2ego) @ lidar2ego
            img['lidar2cam'] = np.asarray(img['lidar2cam'], dtype=np.float64)
            cam_e2g = (self._matrix(info, src['ego2global'], (4, 4), f'images[{cam}].ego2global')
                       if 'ego2global' in src else None)
            grids.append(cam2grid(ego2global, cam_e2g, cam2ego, rigid=False))  # poses not checked rigid
            images[cam] = img
        out = dict(info)
        out.update(
            images=images, cam_names=list(cams), cam2grid=np.stack(grids),
            ego2global=ego2global, lidar2ego=lidar2ego,
            timestamp=info.get('timestamp', 0), data_root=self.data_root,
            label_path=label_path(self.data_prefix['occ'], info['scene_name'], info['token']),
            num_classes=self.class_set.num_classes, free_index=self.class_set.free)
        if not self.test_mode:
            out['ann_info'] = self.parse_ann_info(out)
        return out

    def parse_ann_info(self, info: dict) -> dict:
        """Occupancy frames carry no boxes: an empty annotation (labels come from ``label_path``)."""
        return dict(gt_labels_3d=np.zeros(0, dtype=np.int64))

    def prepare_data(self, index: int) -> dict | None:
        """Run the pipeline on a deep copy of frame ``index`` (no box filtering)."""
        import copy
        results = copy.deepcopy(self.get_data_info(index))
        results['box_type_3d'] = self.box_type_3d
        results['box_mode_3d'] = self.box_mode_3d
        return self.pipeline(results)
