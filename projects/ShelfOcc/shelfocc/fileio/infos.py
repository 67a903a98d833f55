"""Reading the engine's input contract: v2-style info files grouped into ordered scenes.

An info file is a pickle ``{'metainfo': {...}, 'data_list': [info, ...]}``; see the README section
"Input contract" for the keys. Paths are resolved against the data root here, once, so every stage
agrees on the camera parameters and file names of each image.
"""
from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field
from operator import attrgetter

import numpy as np

from shelfocc.core.geometry import check_intrinsics, check_rigid
from shelfocc.core.sequences import group_by_scene
from shelfocc.fileio import InputError, image_size, load_pickle
from shelfocc.fileio.paths import cache_path


@dataclass
class CameraView:
    """One camera image of a frame, with everything needed to place its pixels in the world."""
    name: str
    img_path: str          #: absolute image path
    rel_stem: str          #: image path relative to the data root, without extension
    cam2img: np.ndarray    #: (3, 3) intrinsics at image resolution
    cam2ego: np.ndarray    #: (4, 4)
    ego2global: np.ndarray  #: (4, 4) ego pose at this camera's timestamp
    height: int | None
    width: int | None
    #: this camera's timestamp minus the keyframe's (microseconds; 0 where the info gives none). nuScenes
    #: cameras fire in turn as the LiDAR sweeps past them, up to ~50 ms from the keyframe (LiDAR) time.
    time_offset_us: int = 0

    @property
    def cam2global(self) -> np.ndarray:
        return self.ego2global @ self.cam2ego

    def image_hw(self) -> tuple[int, int]:
        if self.height is None or self.width is None:
            self.height, self.width = image_size(self.img_path)
        return self.height, self.width

    @property
    def rel_path(self) -> str:
        """The image path relative to the data root, with its extension."""
        return self.rel_stem + os.path.splitext(self.img_path)[1]

    def cache_path(self, root: str, ext: str) -> str:
        """This image's cache file under ``root`` (:func:`shelfocc.fileio.paths.cache_path`)."""
        return cache_path(root, self.rel_path, ext)


@dataclass
class Frame:
    """A keyframe: its ego pose and camera views."""
    token: str
    scene_name: str
    timestamp: int
    ego2global: np.ndarray
    cameras: list = field(default_factory=list)
    info: dict = field(default_factory=dict, repr=False)

    def where(self, cam: str | None = None) -> str:
        s = f'scene {self.scene_name}, frame {self.token}'
        return s + (f', camera {cam}' if cam else '')


def load_infos(path: str) -> tuple[dict, list]:
    """``(metainfo, data_list)`` of an info file; raises :class:`InputError` naming the file.

    The one info-file reader of the package. Accepted: mmdet3d v2 infos (``{'metainfo', 'data_list'}``),
    BEVDet/mmdet3d 0.x infos (``{'metadata', 'infos'}``) and a bare list of info dicts (no metainfo).
    """
    obj = load_pickle(path)
    if isinstance(obj, dict) and 'data_list' in obj:
        return dict(obj.get('metainfo', {})), list(obj['data_list'])
    if isinstance(obj, dict) and 'infos' in obj:  # BEVDet/mmdet3d 0.x style
        return dict(obj.get('metadata', {})), list(obj['infos'])
    if isinstance(obj, list):
        return {}, obj
    raise InputError(f'{path}: expected a dict with "data_list" (mmdet3d v2 infos), got '
                     f'{type(obj).__name__} with keys {sorted(obj)[:8] if isinstance(obj, dict) else "-"}')


def _matrix(info_part: dict, key: str, where: str, kind: str) -> np.ndarray:
    if key not in info_part:
        raise InputError(f'{where}: missing key {key!r}')
    try:
        return check_rigid(info_part[key], key) if kind == 'rigid' else check_intrinsics(info_part[key], key)
    except (ValueError, TypeError) as e:
        raise InputError(f'{where}: {e}') from None


def check_path_component(name: str, where: str) -> None:
    """Refuse a scene name or token that would not stay one folder of an output path: empty, ``.``,
    ``..``, or holding a path separator (``gts/<scene>/<token>/``, ``status/<scene>.json`` would then
    be written outside the output folder)."""
    seps = {'/', os.sep} | ({os.altsep} if os.altsep else set())
    if name in ('', '.', '..') or any(c in name for c in seps) or '\0' in name:
        raise InputError(f'{where} {name!r} is not a plain name (it becomes a folder of the output paths; '
                         'no path separators, ".." or ".")')


def check_inside(rel: str, where: str) -> None:
    """Refuse an image path whose place relative to the data root leaves it (``..`` or absolute):
    its cache files ``<cache root>/<rel>`` would be written outside the cache root."""
    norm = os.path.normpath(rel)
    if os.path.isabs(norm) or norm == '..' or norm.startswith('..' + os.sep):
        raise InputError(f'{where} lies outside the data root; its cache files would be written outside '
                         'the cache roots (give img_path relative to --data-root, without "..")')


#: a camera timestamp farther than this (us) from its keyframe's is refused (another unit, another frame)
MAX_CAMERA_OFFSET_US = 500_000


def _camera_offset(ci: dict, frame_ts: int, where: str) -> int:
    """A camera's ``timestamp`` minus its frame's (microseconds; 0 without one)."""
    if ci.get('timestamp') is None:
        return 0
    ts = ci['timestamp']
    if isinstance(ts, bool) or not isinstance(ts, (int, np.integer)) or \
            abs(int(ts) - frame_ts) > MAX_CAMERA_OFFSET_US:
        raise InputError(f'{where}: timestamp {ts!r} must be integer microseconds within '
                         f'{MAX_CAMERA_OFFSET_US / 1e6:g} s of the frame\'s ({frame_ts}); mmdet3d\'s own infos give '
                         'seconds: write the infos with tools/create_data.py, or drop the key to use the frame\'s time')
    return int(ts) - frame_ts


def parse_frame(info: dict, data_root: str, img_prefix: str = 'samples/{cam}', where: str = '') -> Frame:
    """Validate one info dict and resolve its camera paths against ``data_root``."""
    for key in ('token', 'scene_name', 'timestamp', 'ego2global', 'images'):
        if key not in info:
            raise InputError(f'{where}: info {info.get("token", "?")!r} misses key {key!r}')
    try:
        timestamp = int(info['timestamp'])
        if timestamp != info['timestamp']:  # a float with a fraction: seconds (mmdet3d's own infos), not us
            raise ValueError
    except (TypeError, ValueError):
        raise InputError(f'{where}: info {info.get("token", "?")!r}: timestamp must be an integer '
                         f'(microseconds), got {info["timestamp"]!r} (mmdet3d\'s own infos give seconds: write '
                         'the infos with tools/create_data.py)') from None
    frame = Frame(token=str(info['token']), scene_name=str(info['scene_name']),
                  timestamp=timestamp, ego2global=None, info=info)
    fw = f'{where}: {frame.where()}'
    for key, name in (('scene_name', frame.scene_name), ('token', frame.token)):
        check_path_component(name, f'{fw}: {key}')
    frame.ego2global = _matrix(info, 'ego2global', fw, 'rigid')
    if not isinstance(info['images'], dict) or not info['images']:
        raise InputError(f'{fw}: no cameras in "images"')
    for cam, ci in info['images'].items():
        cw = f'{fw}, camera {cam}'
        if 'img_path' not in ci or not ci['img_path']:
            raise InputError(f'{cw}: missing img_path')
        p = str(ci['img_path'])
        if os.path.isabs(p):
            abs_path = p
            rel = os.path.relpath(p, data_root)
        else:
            rel = p if ('/' in p or os.sep in p) else os.path.join(img_prefix.format(cam=cam), p)
            abs_path = os.path.join(data_root, rel)
        check_inside(rel, f'{cw}: img_path {p!r}')
        e2g = _matrix(ci, 'ego2global', cw, 'rigid') if 'ego2global' in ci else frame.ego2global
        frame.cameras.append(CameraView(
            name=str(cam), img_path=abs_path, rel_stem=os.path.splitext(os.path.normpath(rel))[0],
            cam2img=_matrix(ci, 'cam2img', cw, 'intrinsics'), cam2ego=_matrix(ci, 'cam2ego', cw, 'rigid'),
            ego2global=e2g, height=ci.get('height'), width=ci.get('width'),
            time_offset_us=_camera_offset(ci, timestamp, cw)))
    return frame


def group_scenes(infos: Iterable[dict], data_root: str, img_prefix: str = 'samples/{cam}', where: str = '',
                 scenes: Iterable[str] | None = None) -> OrderedDict[str, list[Frame]]:
    """Frames grouped by ``scene_name`` (in first-seen order), each scene sorted by timestamp
    (:func:`shelfocc.core.sequences.group_by_scene`).

    Raises :class:`InputError` on duplicate tokens or invalid infos; ``scenes`` keeps only those names
    (an unknown name is an error).
    """
    parsed = []
    seen = set()
    wanted = None if scenes is None else list(scenes)
    for i, info in enumerate(infos):
        if not isinstance(info, dict):
            raise InputError(f'{where}: data_list[{i}] is a {type(info).__name__}, not a dict')
        name = info.get('scene_name')
        if name is None:
            raise InputError(f'{where}: data_list[{i}] (token {info.get("token", "?")!r}) has no scene_name; '
                             'add it with tools/create_data.py')
        if wanted is not None and name not in wanted:
            continue
        frame = parse_frame(info, data_root, img_prefix, where=f'{where}: data_list[{i}]')
        if frame.token in seen:
            raise InputError(f'{where}: duplicate token {frame.token!r} (scene {name})')
        seen.add(frame.token)
        parsed.append(frame)
    out = group_by_scene(parsed, scene=lambda f: f.info['scene_name'], time=attrgetter('timestamp'))
    if wanted is not None:
        missing = [s for s in wanted if s not in out]
        if missing:
            raise InputError(f'{where}: scenes not in the info file: {missing}')
    return out
