"""nuScenes -> ShelfOcc info files (mmdet3d 1.x v2 layout plus what the label engine needs).

One info per keyframe, ordered by scene then timestamp::

    token, sample_idx, scene_token, scene_name, timestamp (int, microseconds, LiDAR keyframe),
    prev, next ('' at the ends of a scene),
    ego2global (4x4, ego pose at the LiDAR timestamp),
    lidar_points = {lidar_path, lidar2ego, num_pts_feats, timestamp, sample_data_token},
    images = {CAM_*: {img_path, cam2img (3x3), cam2ego (4x4), ego2global (4x4, ego pose at
              **this camera's** timestamp), lidar2cam (4x4), height, width, timestamp,
              sample_data_token}},
    occ_path = 'gts/<scene_name>/<token>' (only where ``labels.npz`` exists there),
    lidar_sweeps / cam_sweeps (optional, newest first).

Paths are relative to the data root (``samples/CAM_FRONT/xxx.jpg``). Matrices are nested lists of
float (``a2b`` maps points of frame ``a`` to frame ``b``). nuScenes quaternions are ``(w, x, y, z)``.
``lidar2cam`` is ``inv(cam2ego) @ inv(cam ego2global) @ lidar ego2global @ lidar2ego``: it
includes the ego motion between the LiDAR and camera timestamps, as in mmdet3d's own infos.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.core.classes import OCC3D_CLASSES
from shelfocc.fileio import InputError
from shelfocc.fileio.paths import LABELS_SUBDIR, label_path, occ_rel_path

if TYPE_CHECKING:
    from nuscenes.nuscenes import NuScenes

    from shelfocc.converters.nuscenes_tables import TableReader

logger = logging.getLogger(__name__)

CAMERAS = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT',
           'CAM_BACK_RIGHT')
LIDAR = 'LIDAR_TOP'
INFO_VERSION = 'shelfocc-nuscenes-1.0'

#: version -> {split name: devkit split key}
SPLITS = {
    'v1.0-trainval': {'train': 'train', 'val': 'val'},
    'v1.0-mini': {'train': 'mini_train', 'val': 'mini_val'},
    'v1.0-test': {'test': 'test'},
}


@dataclass
class NuScenesConverterConfig:
    """Options of the nuScenes converter.

    Attributes:
        max_sweeps: LiDAR sweeps (non-keyframes before each keyframe) to list; 0 = none.
        cam_sweeps: also list camera sweeps (at most ``max_sweeps`` per camera).
        occ_dir: folder of Occ3D GT relative to the data root (``<occ_dir>/<scene>/<token>/labels.npz``).
        check_files: raise when a referenced image or LiDAR file is missing under the data root.
        cameras: camera channels to write.
    """

    max_sweeps: int = 0
    cam_sweeps: bool = False
    occ_dir: str = LABELS_SUBDIR
    check_files: bool = False
    cameras: tuple = CAMERAS


def quaternion_to_matrix(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """``(3, 3) float64`` rotation of a unit quaternion ``(w, x, y, z)`` (nuScenes order)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (4,):
        raise ValueError(f'quaternion must have 4 entries (w, x, y, z), got shape {q.shape}')
    n = np.linalg.norm(q)
    if not abs(n - 1.0) < 1e-3:
        raise ValueError(f'quaternion {q.tolist()} is not unit length (|q| = {n:.6f})')
    w, x, y, z = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def pose_matrix(record: dict, where: str = '') -> np.ndarray:
    """``(4, 4) float64`` transform of a nuScenes record with ``translation`` and ``rotation``."""
    try:
        mat = np.eye(4)
        mat[:3, :3] = quaternion_to_matrix(record['rotation'])
        mat[:3, 3] = np.asarray(record['translation'], dtype=np.float64)
    except (KeyError, ValueError) as e:
        raise InputError(f'{where}: bad pose record {record.get("token", "?")} ({e})') from None
    return mat


def _tolist(mat) -> list:
    return np.asarray(mat, dtype=np.float64).tolist()


class NuScenesInfoBuilder:
    """Builds info dicts from opened tables (``nuscenes.NuScenes`` or :class:`TableReader`).

    Args:
        nusc: the tables.
        root_path: data root (for ``occ_path`` lookup and ``check_files``).
        cfg: converter options.
    """

    def __init__(self, nusc, root_path: str, cfg: NuScenesConverterConfig | None = None):
        self.nusc = nusc
        self.root_path = root_path
        self.cfg = cfg or NuScenesConverterConfig()

    # -- single records ------------------------------------------------------------------------
    def sensor_record(self, sd_token: str) -> tuple[dict, np.ndarray, np.ndarray]:
        """``(sample_data, sensor2ego (4,4), ego2global (4,4))`` of one sample_data token."""
        sd = self.nusc.get('sample_data', sd_token)
        where = f'sample_data {sd_token}'
        cs = self.nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
        pose = self.nusc.get('ego_pose', sd['ego_pose_token'])
        return sd, pose_matrix(cs, where + ' calibrated_sensor'), pose_matrix(pose, where + ' ego_pose')

    def camera_info(self, sd_token: str, lidar2global: np.ndarray | None = None) -> dict:
        sd, cam2ego, ego2global = self.sensor_record(sd_token)
        cs = self.nusc.get('calibrated_sensor', sd['calibrated_sensor_token'])
        k = np.asarray(cs.get('camera_intrinsic') or [], dtype=np.float64)
        if k.shape != (3, 3):
            raise InputError(f'sample_data {sd_token} ({sd["filename"]}): camera_intrinsic must be '
                             f'3x3, got shape {k.shape}')
        self._check_file(sd['filename'], sd_token)
        cam = dict(img_path=sd['filename'], cam2img=_tolist(k), cam2ego=_tolist(cam2ego),
                   ego2global=_tolist(ego2global), height=int(sd['height']), width=int(sd['width']),
                   timestamp=int(sd['timestamp']), sample_data_token=sd['token'])
        if lidar2global is not None:
            cam2global = ego2global @ cam2ego
            cam['lidar2cam'] = _tolist(np.linalg.inv(cam2global) @ lidar2global)
        return cam

    def lidar_info(self, sd_token: str) -> tuple[dict, np.ndarray]:
        sd, lidar2ego, ego2global = self.sensor_record(sd_token)
        self._check_file(sd['filename'], sd_token)
        rec = dict(lidar_path=sd['filename'], lidar2ego=_tolist(lidar2ego), num_pts_feats=5,
                   timestamp=int(sd['timestamp']), sample_data_token=sd['token'])
        return rec, ego2global

    def _check_file(self, rel: str, token: str):
        if self.cfg.check_files and not os.path.isfile(os.path.join(self.root_path, rel)):
            raise InputError(f'sample_data {token}: file {os.path.join(self.root_path, rel)} not found')

    # -- sweeps --------------------------------------------------------------------------------
    def _previous_sweeps(self, sd_token: str):
        """Non-keyframe sample_data tokens before ``sd_token`` (newest first), at most max_sweeps."""
        out = []
        sd = self.nusc.get('sample_data', sd_token)
        while sd['prev'] and len(out) < self.cfg.max_sweeps:
            sd = self.nusc.get('sample_data', sd['prev'])
            if sd['is_key_frame']:
                break
            out.append(sd['token'])
        return out

    # -- samples and scenes --------------------------------------------------------------------
    def sample_info(self, sample: dict, scene: dict) -> dict:
        token = sample['token']
        data = sample.get('data', {})
        if LIDAR not in data:
            raise InputError(f'sample {token} (scene {scene["name"]}): no {LIDAR} keyframe data')
        lidar, lidar_ego2global = self.lidar_info(data[LIDAR])
        lidar2global = lidar_ego2global @ np.asarray(lidar['lidar2ego'])
        images = {}
        for cam in self.cfg.cameras:
            if cam not in data:
                raise InputError(f'sample {token} (scene {scene["name"]}): no {cam} keyframe data')
            images[cam] = self.camera_info(data[cam], lidar2global)
        info = dict(token=token, scene_token=scene['token'], scene_name=scene['name'],
                    timestamp=int(sample['timestamp']), prev=sample['prev'], next=sample['next'],
                    ego2global=_tolist(lidar_ego2global), lidar_points=lidar, images=images)
        if os.path.isfile(label_path(os.path.join(self.root_path, self.cfg.occ_dir), scene['name'], token)):
            info['occ_path'] = occ_rel_path(scene['name'], token, self.cfg.occ_dir)
        if self.cfg.max_sweeps > 0:
            sweeps = []
            for sd_tok in self._previous_sweeps(data[LIDAR]):
                rec, e2g = self.lidar_info(sd_tok)
                sweeps.append(dict(lidar_points=rec, ego2global=_tolist(e2g),
                                   timestamp=rec['timestamp'], sample_data_token=sd_tok))
            info['lidar_sweeps'] = sweeps
            if self.cfg.cam_sweeps:
                info['cam_sweeps'] = {cam: [self.camera_info(t) for t in self._previous_sweeps(data[cam])]
                                      for cam in self.cfg.cameras}
        return info

    def scene_infos(self, scene: dict) -> list:
        """Infos of every keyframe of ``scene``, in temporal order (follows the ``next`` chain)."""
        out, token, seen = [], scene['first_sample_token'], set()
        while token:
            if token in seen:
                raise InputError(f'scene {scene["name"]}: sample chain loops at {token}')
            seen.add(token)
            sample = self.nusc.get('sample', token)
            out.append(self.sample_info(sample, scene))
            token = sample['next']
        ts = [i['timestamp'] for i in out]
        if ts != sorted(ts):
            raise InputError(f'scene {scene["name"]}: keyframe timestamps are not increasing')
        return out


def split_of_scenes(version: str) -> dict:
    """``{scene_name: split}`` from nuscenes-devkit's official splits (empty without the devkit)."""
    try:
        from nuscenes.utils.splits import create_splits_scenes
    except ImportError:
        logger.warning('nuscenes-devkit not installed: no train/val split, all scenes in "all"')
        return {}
    official = create_splits_scenes()
    out = {}
    for split, key in SPLITS.get(version, {}).items():
        for name in official[key]:
            out[name] = split
    return out


def build_infos(nusc: NuScenes | TableReader, root_path: str, version: str,
                cfg: NuScenesConverterConfig | None = None, scenes: Iterable[str] | None = None,
                progress: bool = True) -> dict:
    """``{split: [info, ...]}`` for the scenes of the tables (``scenes``: optional name filter).

    Splits come from :func:`split_of_scenes`; scenes outside them go to ``'other'``; ``'all'``
    holds every converted frame.
    """
    from tqdm import tqdm
    builder = NuScenesInfoBuilder(nusc, root_path, cfg)
    wanted = None if scenes is None else set(scenes)
    all_scenes = sorted(nusc.scene, key=lambda s: s['name'])
    if wanted is not None:
        unknown = wanted - {s['name'] for s in all_scenes}
        if unknown:
            raise InputError(f'scenes not in the {version} tables: {sorted(unknown)}')
        all_scenes = [s for s in all_scenes if s['name'] in wanted]
    split_of = split_of_scenes(version)
    out = {'all': []}
    for scene in tqdm(all_scenes, desc='nuScenes scenes', disable=not progress):
        infos = builder.scene_infos(scene)
        out['all'].extend(infos)
        out.setdefault(split_of.get(scene['name'], 'other'), []).extend(dict(i) for i in infos)
    for infos in out.values():
        for i, info in enumerate(infos):
            info['sample_idx'] = i
    return out


def metainfo(version: str, split: str, cameras: Sequence[str] = CAMERAS) -> dict:
    return dict(dataset='nuscenes', version=version, split=split, info_version=INFO_VERSION,
                classes=list(OCC3D_CLASSES), cameras=list(cameras))


def create_nuscenes_infos(root_path: str, version: str, out_dir: str, extra_tag: str = 'shelfocc_nuscenes',
                          cfg: NuScenesConverterConfig | None = None, scenes: Iterable[str] | None = None,
                          table_dir: str | None = None, use_devkit: bool | None = None) -> dict:
    """Convert raw nuScenes and write ``<out_dir>/<extra_tag>_infos_<split>.pkl``.

    Returns ``{split: path}`` of the files written (``all`` always; ``train``/``val``/``test``/
    ``other`` where they have frames).
    """
    from shelfocc.converters.nuscenes_tables import load_tables
    from shelfocc.fileio import write_pickle
    cfg = cfg or NuScenesConverterConfig()
    nusc = load_tables(root_path, version, table_dir=table_dir, use_devkit=use_devkit)
    by_split = build_infos(nusc, root_path, version, cfg, scenes=scenes)
    written = {}
    for split, infos in by_split.items():
        if not infos and split != 'all':
            continue
        path = os.path.join(out_dir, f'{extra_tag}_infos_{split}.pkl')
        write_pickle(path, dict(metainfo=metainfo(version, split, cfg.cameras), data_list=infos))
        written[split] = path
        logger.info('%s: %d frames of %d scenes', path, len(infos),
                    len({i['scene_name'] for i in infos}))
    return written
