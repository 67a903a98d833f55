"""nerfstudio ``transforms.json`` -> ShelfOcc info files (the label engine's input contract).

Your own cameras: a calibrated multi-camera rig on a vehicle, posed by SfM/SLAM, written in
nerfstudio's data format plus a few documented keys. One ``transforms.json`` is one scene.

Keys read (nerfstudio's own, per frame or at the top level as nerfstudio allows)::

    frames[i].file_path          image path relative to the transforms.json folder
    frames[i].transform_matrix   4x4 (or 3x4) camera-to-world, nerfstudio/OpenGL camera axes
                                 (x right, y up, z back; the camera looks along -z)
    fl_x, fl_y, cx, cy, w, h     pinhole intrinsics in pixels, pixel-edge convention (the centre of
                                 the top-left pixel is (0.5, 0.5), as in nerfstudio and COLMAP)
    camera_model, k1..k4, p1, p2 only PINHOLE / SIMPLE_PINHOLE / OPENCV with zero distortion are
                                 accepted: undistort the images first
    train_filenames, val_filenames, test_filenames   optional, read with ``split_by='filenames'``

ShelfOcc keys::

    frames[i].camera             rig camera name (a key of ``rig``)
    frames[i].timestamp          image timestamp, seconds (float)
    frames[i].frame              keyframe index: the images with the same index form one sample
    frames[i].sample_token       optional; the sample's token (the same on all its images)
    scene_name                   optional; default: the name of the folder of transforms.json
    rig = {camera: {cam2ego: 4x4}}   camera-to-ego mounts, OpenCV camera axes (x right, y down,
                                 z forward), ego frame as nuScenes (x forward, y left, z up, origin
                                 on the ground under the rear axle)

The world frame of ``transform_matrix`` becomes the engine's global frame: it must be metric and
have z up (the ground prior works in vertical global columns); ``tools/check_data.py`` checks it.

Poses. A camera-to-world matrix in OpenGL axes becomes OpenCV axes by
``c2w_opencv = c2w_opengl @ OPENCV2OPENGL`` (:data:`OPENCV2OPENGL` maps OpenCV camera coordinates
to OpenGL ones, flipping y and z; it is its own inverse). Each image's ego pose is then
``ego2global = c2w_opencv @ inv(cam2ego)``, written per camera. A sample's own ``ego2global`` and
``timestamp`` (the frame its labels are in) are those of its reference camera (``ref_camera``,
default: the first camera of ``rig``): without a LiDAR there is no keyframe sensor, and taking one
camera's pose keeps the grid exactly where that camera's ego was, with no interpolation.

Output: the same v2-style infos as :mod:`shelfocc.converters.nuscenes_converter` (``token``,
``scene_name``, ``timestamp`` in integer microseconds, ``prev``/``next``, ``ego2global``,
``images`` with ``img_path`` relative to the root, ``cam2img``, ``cam2ego``, per-camera
``ego2global``, ``height``, ``width``, ``timestamp``, ``sample_data_token``); ``occ_path`` only where
a GT ``<root>/<occ_dir>/<scene>/<token>/labels.npz`` exists. Image paths stay relative to the
root, so depth and semantic caches are keyed by them as for nuScenes. A multi-camera COLMAP text
model goes through the same steps (:mod:`shelfocc.converters.colmap`, :func:`infos_from_images`).
"""
from __future__ import annotations

import hashlib
import logging
import math
import os
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shelfocc.core.classes import OCC3D_CLASSES
from shelfocc.core.geometry import check_intrinsics, check_rigid, invert_rigid
from shelfocc.fileio import InputError, load_json, write_pickle
from shelfocc.fileio.paths import LABELS_SUBDIR, label_path, occ_rel_path

logger = logging.getLogger(__name__)

INFO_VERSION = 'shelfocc-nerfstudio-1.0'
TRANSFORMS = 'transforms.json'

#: ``(4, 4)`` OpenCV camera coordinates -> OpenGL (nerfstudio) camera coordinates: x stays, y and z
#: flip. ``c2w_opencv = c2w_opengl @ OPENCV2OPENGL``; the matrix is its own inverse.
OPENCV2OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])

INTRINSIC_KEYS = ('fl_x', 'fl_y', 'cx', 'cy', 'w', 'h')
DISTORTION_KEYS = ('k1', 'k2', 'k3', 'k4', 'p1', 'p2')
PINHOLE_MODELS = ('PINHOLE', 'SIMPLE_PINHOLE', 'OPENCV')
SPLIT_BY = ('none', 'interval', 'filenames')


@dataclass
class NerfstudioConverterConfig:
    """Options of the nerfstudio converter.

    Attributes:
        scene_name: overrides the file's ``scene_name`` (default: it, else the root folder's name).
        ref_camera: camera whose ego pose and timestamp are the sample's (default: first of ``rig``).
        split_by: ``'none'`` (one ``all`` file), ``'interval'`` (sample ``k`` of the scene is val
            when ``k % val_every == val_every - 1``, else train) or ``'filenames'`` (nerfstudio's
            ``train_filenames`` / ``val_filenames`` / ``test_filenames``; a sample's images must
            all be in one list, unlisted samples go to ``other``).
        val_every: the period of ``split_by='interval'``.
        occ_dir: folder of optional GT relative to the root (``<occ_dir>/<scene>/<token>/labels.npz``).
        check_files: raise when an image is missing under the root.
    """

    scene_name: str | None = None
    ref_camera: str | None = None
    split_by: str = 'none'
    val_every: int = 5
    occ_dir: str = LABELS_SUBDIR
    check_files: bool = False


@dataclass
class NerfstudioImage:
    """One parsed ``frames[index]`` entry."""
    index: int
    camera: str
    frame: int
    timestamp_us: int
    img_path: str            #: relative to the root, normalised
    cam2global: np.ndarray   #: (4, 4) OpenCV camera -> world
    cam2img: np.ndarray      #: (3, 3)
    width: int
    height: int
    sample_token: str | None
    label: str = ''          #: how error messages name the image (default ``frames[index]``)

    @property
    def where(self) -> str:
        return self.label or f'frames[{self.index}]'


def _token(*parts) -> str:
    return hashlib.md5('/'.join(['shelfocc-nerfstudio', *map(str, parts)]).encode()).hexdigest()


def _number(entry: dict, meta: dict, key: str, where: str) -> float:
    """``entry[key]``, else the top-level ``meta[key]`` (nerfstudio's per-frame override rule)."""
    value = entry.get(key, meta.get(key))
    if value is None:
        raise InputError(f'{where}: missing key {key!r} (neither in the frame nor at the top level)')
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f'{where}: key {key!r} is not a number ({value!r})') from None
    if not math.isfinite(value):
        raise InputError(f'{where}: key {key!r} is not finite ({value!r})')
    return value


def _rigid(value, where: str, key: str) -> np.ndarray:
    """A checked ``(4, 4)`` rigid transform of a 4x4 or 3x4 nested list (nerfstudio writes both)."""
    try:
        m = np.asarray(value, dtype=np.float64)
        if m.shape == (3, 4):
            m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
        return check_rigid(m, key)
    except (ValueError, TypeError) as e:
        raise InputError(f'{where}: {e}') from None


def parse_rig(meta: dict, path: str) -> OrderedDict[str, np.ndarray]:
    """``{camera: cam2ego (4, 4)}`` of the top-level ``rig``, in file order."""
    rig = meta.get('rig')
    if not isinstance(rig, dict) or not rig:
        raise InputError(f'{path}: missing key \'rig\' (top level: {{camera: {{"cam2ego": 4x4}}}}, OpenCV '
                         'camera axes, nuScenes ego frame)')
    out = OrderedDict()
    for cam, entry in rig.items():
        where = f'{path}: rig[{cam!r}]'
        if not isinstance(entry, dict) or 'cam2ego' not in entry:
            raise InputError(f'{where}: missing key \'cam2ego\'')
        out[str(cam)] = _rigid(entry['cam2ego'], where, 'cam2ego')
    return out


def rel_image_path(file_path: object, root: str, where: str) -> str:
    """``file_path`` relative to ``root``, normalised (a bare name gets ``./``); :class:`InputError` outside it."""
    if not isinstance(file_path, str) or not file_path:
        raise InputError(f'{where}: key \'file_path\' must be a non-empty string, got {file_path!r}')
    rel = os.path.relpath(file_path, root) if os.path.isabs(file_path) else file_path
    rel = os.path.normpath(rel)
    if rel.startswith('..'):
        raise InputError(f'{where}: file_path {file_path!r} lies outside the root {root}: caches are keyed '
                         'by the path relative to the root')
    # a bare file name would take the engine's per-camera folder prefix (samples/{cam}): keep it explicit
    return rel.replace(os.sep, '/') if ('/' in rel or os.sep in rel) else './' + rel


def parse_image(entry: object, index: int, meta: dict, rig: dict, root: str, path: str) -> NerfstudioImage:
    """Validate ``frames[index]``; raises :class:`InputError` naming the file, the index and the key."""
    where = f'{path}: frames[{index}]'
    if not isinstance(entry, dict):
        raise InputError(f'{where}: expected an object, got {type(entry).__name__}')
    for key in ('file_path', 'transform_matrix', 'camera', 'timestamp', 'frame'):
        if key not in entry:
            raise InputError(f'{where}: missing key {key!r}')
    cam = str(entry['camera'])
    if cam not in rig:
        raise InputError(f'{where}: key \'camera\' is {cam!r}, not a camera of the rig {list(rig)}')
    where = f'{where} (camera {cam})'
    model = str(entry.get('camera_model', meta.get('camera_model', 'PINHOLE'))).upper()
    if model not in PINHOLE_MODELS:
        raise InputError(f'{where}: camera_model {model!r} is not a pinhole model; undistort the images '
                         f'first ({PINHOLE_MODELS})')
    for key in DISTORTION_KEYS:
        if key in entry or key in meta:
            if _number(entry, meta, key, where) != 0.0:
                raise InputError(f'{where}: key {key!r} is a non-zero distortion coefficient; the engine is '
                                 'pinhole-only: undistort the images and write their new intrinsics')
    fx, fy, cx, cy, w, h = (_number(entry, meta, k, where) for k in INTRINSIC_KEYS)
    if w != int(w) or h != int(h) or w < 1 or h < 1:
        raise InputError(f'{where}: image size w={w}, h={h} must be positive integers')
    try:
        k = check_intrinsics([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], 'fl_x/fl_y/cx/cy')
    except ValueError as e:
        raise InputError(f'{where}: {e}') from None
    c2w_gl = _rigid(entry['transform_matrix'], where, 'transform_matrix')
    frame = entry['frame']
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
        raise InputError(f'{where}: key \'frame\' must be an integer keyframe index, got {frame!r}')
    ts = entry['timestamp']
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts):
        raise InputError(f'{where}: key \'timestamp\' must be a finite number of seconds, got {ts!r}')
    token = entry.get('sample_token')
    if token is not None and (not isinstance(token, str) or not token):
        raise InputError(f'{where}: key \'sample_token\' must be a non-empty string, got {token!r}')
    return NerfstudioImage(index=index, camera=cam, frame=int(frame), timestamp_us=int(round(ts * 1e6)),
                           img_path=rel_image_path(entry['file_path'], root, where),
                           cam2global=c2w_gl @ OPENCV2OPENGL, cam2img=k, width=int(w), height=int(h),
                           sample_token=token)


def group_samples(images: list[NerfstudioImage], rig: dict, path: str) -> list[list[NerfstudioImage]]:
    """Images grouped by keyframe index (ascending), each group in rig order, every rig camera once."""
    groups: dict[int, dict[str, NerfstudioImage]] = {}
    for im in images:
        g = groups.setdefault(im.frame, {})
        if im.camera in g:
            raise InputError(f'{path}: {im.where}: camera {im.camera!r} appears twice in keyframe '
                             f'{im.frame} (also {g[im.camera].where})')
        g[im.camera] = im
    out = []
    for f in sorted(groups):
        g = groups[f]
        missing = [c for c in rig if c not in g]
        if missing:
            have = ', '.join(im.where for im in g.values())
            raise InputError(f'{path}: keyframe {f} ({have}): misses camera(s) {missing}; every keyframe needs '
                             f'every rig camera {list(rig)}')
        tokens = {im.sample_token for im in g.values()}
        if len(tokens) > 1:
            raise InputError(f'{path}: keyframe {f}: its images disagree on sample_token '
                             f'({sorted(map(str, tokens))})')
        out.append([g[c] for c in rig])
    return out


#: The ego poses two cameras of one keyframe imply may differ by this much (m, deg) plus what an ego at
#: MAX_SPEED m/s, turning at MAX_YAW_RATE deg/s, moves between their timestamps.
EGO_TOL_M, EGO_TOL_DEG, MAX_SPEED, MAX_YAW_RATE = 0.5, 5.0, 40.0, 60.0


def _warn_disagreeing_egos(group: list, cams: dict, ref: str, path: str) -> None:
    """Log a warning when a camera's implied ego pose is far from the reference camera's (a wrong rig)."""
    e_ref = np.asarray(cams[ref]['ego2global'])
    t_ref = cams[ref]['timestamp']
    for im in group:
        e = np.asarray(cams[im.camera]['ego2global'])
        dt = abs(im.timestamp_us - t_ref) * 1e-6
        off = float(np.linalg.norm(e[:3, 3] - e_ref[:3, 3]))
        rot = np.degrees(np.arccos(np.clip((np.trace(e_ref[:3, :3].T @ e[:3, :3]) - 1) / 2, -1.0, 1.0)))
        if off > EGO_TOL_M + MAX_SPEED * dt or rot > EGO_TOL_DEG + MAX_YAW_RATE * dt:
            logger.warning('%s: %s (camera %s, keyframe %d): its pose and rig mount put the ego %.2f m and '
                           '%.1f deg from where camera %s puts it (%.0f ms apart): a wrong cam2ego in rig? (run '
                           'tools/check_data.py)', path, im.where, im.camera, im.frame, off, rot, ref, dt * 1e3)


def _split_of_images(meta: dict, path: str) -> dict:
    out = {}
    for split in ('train', 'val', 'test'):
        for name in meta.get(f'{split}_filenames', []) or []:
            out[os.path.normpath(str(name))] = split
    if not out:
        raise InputError(f'{path}: split_by=filenames but no train_filenames / val_filenames / test_filenames')
    return out


def check_options(cfg: NerfstudioConverterConfig) -> None:
    """:class:`InputError` on a bad ``split_by`` / ``val_every``."""
    if cfg.split_by not in SPLIT_BY:
        raise InputError(f'split_by must be one of {SPLIT_BY}, got {cfg.split_by!r}')
    if cfg.split_by == 'interval' and cfg.val_every < 1:
        raise InputError(f'val_every must be >= 1, got {cfg.val_every}')


def build_infos(meta: dict, root: str, cfg: NerfstudioConverterConfig | None = None,
                path: str | None = None) -> dict:
    """``{split: [info, ...]}`` of a parsed ``transforms.json`` (``'all'`` holds every sample).

    Args:
        meta: the parsed JSON.
        root: the folder image paths are relative to (the folder of the file).
        cfg: converter options.
        path: the file's path, for error messages.
    """
    cfg = cfg or NerfstudioConverterConfig()
    path = path or os.path.join(root, TRANSFORMS)
    check_options(cfg)
    if not isinstance(meta, dict):
        raise InputError(f'{path}: expected a JSON object, got {type(meta).__name__}')
    rig = parse_rig(meta, path)
    frames = meta.get('frames')
    if not isinstance(frames, list) or not frames:
        raise InputError(f'{path}: missing key \'frames\' (a non-empty list)')
    images = [parse_image(e, i, meta, rig, root, path) for i, e in enumerate(frames)]
    return infos_from_images(images, rig, meta, root, cfg, path)


def infos_from_images(images: list[NerfstudioImage], rig: OrderedDict[str, np.ndarray], meta: dict, root: str,
                      cfg: NerfstudioConverterConfig, path: str) -> dict:
    """``{split: [info, ...]}`` of parsed images (what :func:`build_infos` returns; the COLMAP reader's
    images go through it too).

    Args:
        images: every image, parsed (OpenCV ``cam2global``).
        rig: ``{camera: cam2ego (4, 4)}``; its first camera is the default reference camera.
        meta: the top-level keys that name the scene (``scene_name``) and the splits
            (``train_filenames``, ...).
        root: the folder image paths are relative to; cfg: converter options; path: the file named in errors.
    """
    ref = cfg.ref_camera or next(iter(rig))
    if ref not in rig:
        raise InputError(f'{path}: ref_camera {ref!r} is not a camera of the rig {list(rig)}')
    scene = cfg.scene_name or meta.get('scene_name') or os.path.basename(os.path.abspath(root))
    samples = group_samples(images, rig, path)
    split_of_image = _split_of_images(meta, path) if cfg.split_by == 'filenames' else None
    rig_inv = {c: invert_rigid(m) for c, m in rig.items()}
    infos, splits = [], []
    for k, group in enumerate(samples):
        cams = {}
        for im in group:
            where = f'{path}: {im.where}'
            if cfg.check_files and not os.path.isfile(os.path.join(root, im.img_path)):
                raise InputError(f'{where}: image {os.path.join(root, im.img_path)} not found')
            cams[im.camera] = dict(
                img_path=im.img_path, cam2img=im.cam2img.tolist(), cam2ego=rig[im.camera].tolist(),
                ego2global=(im.cam2global @ rig_inv[im.camera]).tolist(), height=im.height, width=im.width,
                timestamp=im.timestamp_us, sample_data_token=_token(scene, im.img_path))
        ref_im = group[list(rig).index(ref)]
        _warn_disagreeing_egos(group, cams, ref, path)
        token = ref_im.sample_token or _token(scene, ref_im.frame)
        info = dict(token=token, scene_token=_token(scene), scene_name=str(scene), timestamp=ref_im.timestamp_us,
                    frame_idx=k, prev='', next='', ego2global=cams[ref]['ego2global'], images=cams)
        if os.path.isfile(label_path(os.path.join(root, cfg.occ_dir), str(scene), token)):
            info['occ_path'] = occ_rel_path(str(scene), token, cfg.occ_dir)
        infos.append(info)
        if cfg.split_by == 'interval':
            splits.append('val' if k % cfg.val_every == cfg.val_every - 1 else 'train')
        elif cfg.split_by == 'filenames':
            names = {split_of_image.get(os.path.normpath(im.img_path), 'other') for im in group}
            if len(names) > 1:
                raise InputError(f'{path}: keyframe {group[0].frame}: its images are in different splits '
                                 f'{sorted(names)} (train_filenames / val_filenames / test_filenames)')
            splits.append(names.pop())
    ts = [i['timestamp'] for i in infos]
    if len(set(ts)) != len(ts):
        raise InputError(f'{path}: two keyframes share the reference camera {ref!r} timestamp')
    if len({i['token'] for i in infos}) != len(infos):
        raise InputError(f'{path}: duplicate sample_token across keyframes')
    if ts != sorted(ts):
        logger.warning('%s: keyframe timestamps are not increasing with the keyframe index; the engine orders '
                       'frames by timestamp (tools/check_data.py reports it)', path)
    for a, b in zip(infos, infos[1:]):
        a['next'], b['prev'] = b['token'], a['token']
    out = {'all': infos}
    for info, split in zip(infos, splits):
        out.setdefault(split, []).append(dict(info))
    for split_infos in out.values():
        for i, info in enumerate(split_infos):
            info['sample_idx'] = i
    return out


def metainfo(split: str, cameras: Sequence[str], dataset: str = 'nerfstudio', version: str = INFO_VERSION) -> dict:
    return dict(dataset=dataset, version=version, split=split, info_version=version,
                classes=list(OCC3D_CLASSES), cameras=list(cameras))


def write_infos(by_split: dict, out_dir: str, extra_tag: str, dataset: str = 'nerfstudio',
                version: str = INFO_VERSION) -> dict:
    """Write ``<out_dir>/<extra_tag>_infos_<split>.pkl`` of ``{split: infos}``, each atomically; returns
    ``{split: path}``."""
    cameras = list(by_split['all'][0]['images'])
    written = {}
    for split, infos in by_split.items():
        out = os.path.join(out_dir, f'{extra_tag}_infos_{split}.pkl')
        write_pickle(out, dict(metainfo=metainfo(split, cameras, dataset, version), data_list=infos))
        written[split] = out
        logger.info('%s: %d samples of scene %s', out, len(infos), infos[0]['scene_name'])
    return written


def create_nerfstudio_infos(root: str, out_dir: str, extra_tag: str = 'shelfocc_nerfstudio',
                            cfg: NerfstudioConverterConfig | None = None, transforms: str | None = None) -> dict:
    """Convert ``<root>/transforms.json`` (or ``transforms``) and write ``<out_dir>/<extra_tag>_infos_<split>.pkl``.

    Returns ``{split: path}`` of the files written (``all`` always). Each file is written atomically.
    """
    cfg = cfg or NerfstudioConverterConfig()
    path = transforms or os.path.join(root, TRANSFORMS)
    meta = load_json(path, 'nerfstudio transforms file')
    return write_infos(build_infos(meta, root, cfg, path), out_dir, extra_tag)
