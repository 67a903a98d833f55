"""A multi-camera COLMAP text model + a rig file -> ShelfOcc info files (same contract as nerfstudio's).

Your own cameras, posed by COLMAP (``colmap mapper`` / ``rig_bundle_adjuster``, or
``model_converter --output_type TXT`` of a binary model). Read::

    <model>/cameras.txt   CAMERA_ID MODEL WIDTH HEIGHT PARAMS...   (one line per camera)
    <model>/images.txt    IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then one line of 2D points
                          (two lines per image, as COLMAP writes them; the points are not read)
    <rig>                 a small JSON file (below)

Camera models: ``SIMPLE_PINHOLE`` (f, cx, cy), ``PINHOLE`` (fx, fy, cx, cy) and ``OPENCV`` (fx, fy, cx,
cy, k1, k2, p1, p2) with all four distortion coefficients zero; any other model, or distortion, is an
error naming the line: undistort first (``colmap image_undistorter`` writes a PINHOLE model). The
principal point is passed through as written, as the nerfstudio converter does.

Poses. ``QW QX QY QZ`` (scalar first) and ``TX TY TZ`` are **world-to-camera**: a world point ``X``
is ``R(q) X + t`` in the camera, whose axes are OpenCV's (x right, y down, z forward). So
``cam2global = inv([R(q) | t])`` with no axis change, and each image's ego pose is
``cam2global @ inv(cam2ego)``, as for nerfstudio.

The rig file::

    {"rig": {"<camera>": {"cam2ego": 4x4}, ...},     OpenCV camera axes, nuScenes ego frame; the
                                                     first camera is the default reference camera
     "scene_name": "...",                            optional (default: the image root's folder name)
     "fps": 10.0,                                    keyframe rate, for images without a timestamp
     "images": {"<NAME>": {"camera": ..., "frame": k, "timestamp": s, "sample_token": ...}},  optional
     "train_filenames": [...], ...}                  optional, for split_by='filenames'

An image's rig camera and keyframe come from ``images[NAME]`` when listed there, else from its name
``.../<camera>/<frame>.<ext>`` (the parent folder is the rig camera, the file stem the integer
keyframe index); its timestamp from ``images[NAME].timestamp``, else ``frame / fps``. Images with the
same keyframe index form one sample, which needs every rig camera once. ``NAME`` is relative to the
image root (COLMAP's ``--image_path``), so caches are keyed by it.

Scale and orientation are the user's: the engine needs a **metric world with z up** (the ground
prior works in vertical columns). A COLMAP reconstruction has neither by itself: align it first
(``colmap model_aligner`` to GPS or known positions), or give ``scale``. The metric scale is checked
where the rig allows: the camera baselines of each keyframe, seen in the model (after removing the
ego motion between the cameras' timestamps), must be the rig's ``cam2ego`` baselines; a model off by
more than ``scale_tol`` is refused with the factor it appears to be off by. ``tools/check_data.py``
then checks the z axis, the mounts and the motion.
"""
from __future__ import annotations

import logging
import math
import os
import re
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from shelfocc.converters.nerfstudio import (
    NerfstudioConverterConfig,
    NerfstudioImage,
    check_options,
    group_samples,
    infos_from_images,
    parse_rig,
    rel_image_path,
    write_infos,
)
from shelfocc.converters.nuscenes_converter import quaternion_to_matrix
from shelfocc.core.geometry import check_intrinsics, invert_rigid
from shelfocc.fileio import InputError, load_json

logger = logging.getLogger(__name__)

INFO_VERSION = 'shelfocc-colmap-1.0'
#: Camera model -> number of parameters (the models read; others are refused).
CAMERA_MODELS = {'SIMPLE_PINHOLE': 3, 'PINHOLE': 4, 'OPENCV': 8}
_NAME_RE = re.compile(r'(?:^|.*/)([^/]+)/(\d+)\.[^./]+$')


@dataclass
class ColmapConverterConfig(NerfstudioConverterConfig):
    """Options of the COLMAP reader (the nerfstudio converter's, plus the scale).

    Attributes:
        scale: multiply the model's world coordinates by this (a model in other units; None: 1).
        scale_tol: refuse a model whose camera baselines differ from the rig's by more than this
            fraction (after ``scale``); None skips the check.
    """

    scale: float | None = None
    scale_tol: float | None = 0.05


@dataclass
class ColmapCamera:
    """One ``cameras.txt`` line: ``(3, 3)`` pinhole matrix and image size."""
    cam2img: np.ndarray
    width: int
    height: int


def _lines(path: str) -> list[tuple[int, str]]:
    """``(line number, text)`` of a COLMAP text file, comments dropped (blank lines kept)."""
    try:
        with open(path, encoding='utf-8') as f:
            text = f.read()
    except FileNotFoundError:
        raise InputError(f'{path}: not found (a COLMAP text model; convert a binary one with '
                         '"colmap model_converter --output_type TXT")') from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f'{path}: unreadable ({e})') from None
    return [(n, line.rstrip('\r\n')) for n, line in enumerate(text.split('\n'), 1) if not line.startswith('#')]


def _floats(tokens: list[str], where: str, what: str) -> list[float]:
    try:
        out = [float(t) for t in tokens]
    except ValueError:
        raise InputError(f'{where}: {what} must be numbers, got {tokens}') from None
    if not all(math.isfinite(v) for v in out):
        raise InputError(f'{where}: {what} must be finite, got {tokens}')
    return out


def read_cameras(path: str) -> dict[int, ColmapCamera]:
    """``{CAMERA_ID: camera}`` of a ``cameras.txt``; :class:`InputError` naming the line."""
    cams = {}
    for n, line in _lines(path):
        tok = line.split()
        if not tok:
            continue
        where = f'{path}:{n}'
        if len(tok) < 4:
            raise InputError(f'{where}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS..., got {line!r}')
        model = tok[1].upper()
        if model not in CAMERA_MODELS:
            raise InputError(f'{where}: camera model {model} is not read ({", ".join(CAMERA_MODELS)} only): '
                             'undistort the images first (colmap image_undistorter)')
        if len(tok) - 4 != CAMERA_MODELS[model]:
            raise InputError(f'{where}: {model} takes {CAMERA_MODELS[model]} parameters, got {len(tok) - 4}')
        try:
            cam_id, w, h = int(tok[0]), int(tok[2]), int(tok[3])
        except ValueError:
            raise InputError(f'{where}: CAMERA_ID, WIDTH and HEIGHT must be integers, got {tok[:4]}') from None
        if w < 1 or h < 1:
            raise InputError(f'{where}: image size {w} x {h} must be positive')
        p = _floats(tok[4:], where, f'{model} parameters')
        if model == 'SIMPLE_PINHOLE':
            p = [p[0], p[0], p[1], p[2]]
        elif model == 'OPENCV' and any(v != 0.0 for v in p[4:]):
            raise InputError(f'{where}: OPENCV distortion k1, k2, p1, p2 = {p[4:]} is not zero; the engine is '
                             'pinhole-only: undistort the images first (colmap image_undistorter)')
        try:
            k = check_intrinsics([[p[0], 0.0, p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]], 'fx/fy/cx/cy')
        except ValueError as e:
            raise InputError(f'{where}: {e}') from None
        if cam_id in cams:
            raise InputError(f'{where}: CAMERA_ID {cam_id} appears twice')
        cams[cam_id] = ColmapCamera(k, w, h)
    if not cams:
        raise InputError(f'{path}: no camera')
    return cams


def world2cam_matrix(q: list[float], t: list[float]) -> np.ndarray:
    """``(4, 4)`` world-to-camera transform of COLMAP's ``QW QX QY QZ`` and ``TX TY TZ``."""
    m = np.eye(4)
    m[:3, :3] = quaternion_to_matrix(q)
    m[:3, 3] = t
    return m


def read_images(path: str) -> list[tuple[str, int, np.ndarray, str]]:
    """``[(where, CAMERA_ID, cam2global (4, 4) OpenCV axes, NAME), ...]`` of an ``images.txt``."""
    out, seen = [], {}
    lines = _lines(path)
    i = 0
    while i < len(lines):
        n, line = lines[i]
        if not line.strip():
            i += 1
            continue
        where = f'{path}:{n}'
        tok = line.split(maxsplit=9)
        if len(tok) != 10:
            raise InputError(f'{where}: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got {line!r}')
        vals = _floats(tok[1:8], where, 'QW QX QY QZ TX TY TZ')
        try:
            image_id, cam_id = int(tok[0]), int(tok[8])
        except ValueError:
            raise InputError(f'{where}: IMAGE_ID and CAMERA_ID must be integers, got {tok[0]!r}, {tok[8]!r}') from None
        try:
            w2c = world2cam_matrix(vals[:4], vals[4:])
        except ValueError as e:
            raise InputError(f'{where}: image {image_id}: {e}') from None
        name = tok[9].strip()
        if name in seen:
            raise InputError(f'{where}: image {name!r} appears twice (also line {seen[name]})')
        seen[name] = n
        out.append((f'image {image_id} {name!r} ({where})', cam_id, invert_rigid(w2c), name))
        i += 2                                   # the POINTS2D line (possibly empty) follows
    if not out:
        raise InputError(f'{path}: no image')
    return out


def _assign(name: str, listed: dict, fps: float | None, rig_path: str,
            where: str) -> tuple[str, int, float, str | None]:
    """``(camera, frame, timestamp s, sample_token)`` of an image, from the rig file or its name."""
    entry = listed.get(name)
    if entry is not None:
        if not isinstance(entry, dict) or 'camera' not in entry or 'frame' not in entry:
            raise InputError(f'{rig_path}: images[{name!r}]: needs keys "camera" and "frame"')
        cam, frame = str(entry['camera']), entry['frame']
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise InputError(f'{rig_path}: images[{name!r}]: "frame" must be an integer, got {frame!r}')
        ts, token = entry.get('timestamp'), entry.get('sample_token')
    else:
        m = _NAME_RE.match(name.replace(os.sep, '/'))
        if m is None:
            raise InputError(f'{where}: the name is not <camera>/<frame>.<ext> (an integer frame) and the rig file '
                             f'{rig_path} does not list it under "images"')
        cam, frame, ts, token = m.group(1), int(m.group(2)), None, None
    if ts is None:
        if fps is None:
            raise InputError(f'{where}: no timestamp: give "fps" in {rig_path} or images[{name!r}].timestamp')
        ts = frame / fps
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts):
        raise InputError(f'{rig_path}: images[{name!r}]: "timestamp" must be a finite number of seconds, got {ts!r}')
    return cam, int(frame), float(ts), token


def _check_scale(samples: list[list[NerfstudioImage]], rig: dict, tol: float | None, path: str) -> float | None:
    """The factor the model's camera baselines are of the rig's (least squares over every keyframe), or
    None when the rig has no baseline; :class:`InputError` when it is off by more than ``tol``.

    Per keyframe and non-reference camera ``i``: ``d = c_i - c_ref - v (t_i - t_ref)`` (model camera
    centres; ``v`` the reference camera's velocity by central differences over the keyframes) against
    ``b = R_i r_i - R_ref r_ref`` (the rig translations ``r`` turned into the world by each camera's ego
    rotation, which the scale does not change); the factor is ``sum(d . b) / sum(b . b)``."""
    if tol is None or len(rig) < 2:
        return None
    cams = list(rig)
    ref_c = np.array([g[0].cam2global[:3, 3] for g in samples])
    ref_t = np.array([g[0].timestamp_us * 1e-6 for g in samples])
    num = den = 0.0
    for k, group in enumerate(samples):
        lo, hi = max(k - 1, 0), min(k + 1, len(samples) - 1)
        v = (ref_c[hi] - ref_c[lo]) / (ref_t[hi] - ref_t[lo]) if hi > lo and ref_t[hi] != ref_t[lo] else 0.0
        e_ref = group[0].cam2global[:3, :3] @ rig[cams[0]][:3, :3].T
        for im in group[1:]:
            e_i = im.cam2global[:3, :3] @ rig[im.camera][:3, :3].T
            b = e_i @ rig[im.camera][:3, 3] - e_ref @ rig[cams[0]][:3, 3]
            d = im.cam2global[:3, 3] - group[0].cam2global[:3, 3] - v * (im.timestamp_us - group[0].timestamp_us) * 1e-6
            num += float(d @ b)
            den += float(b @ b)
    if den < 1e-6:
        return None
    factor = num / den
    if factor <= 0:
        raise InputError(f'{path}: the model\'s camera baselines point against the rig\'s (factor {factor:.3g}): '
                         'a wrong rig or a mirrored model')
    if not abs(factor - 1.0) <= tol:
        raise InputError(f'{path}: the model is not metric: its camera baselines are {factor:.3g} times the rig\'s '
                         f'cam2ego baselines; align the model (colmap model_aligner) or pass scale={1 / factor:.4g}')
    return factor


def build_colmap_infos(model_dir: str, rig_file: str, root: str, cfg: ColmapConverterConfig | None = None) -> dict:
    """``{split: [info, ...]}`` of a COLMAP text model (``'all'`` holds every sample).

    Args:
        model_dir: folder of ``cameras.txt`` and ``images.txt``.
        rig_file: the rig JSON (module docstring).
        root: the image root; image ``NAME`` s are relative to it.
        cfg: options.
    """
    cfg = cfg or ColmapConverterConfig()
    check_options(cfg)
    scale = 1.0 if cfg.scale is None else float(cfg.scale)
    if not scale > 0 or not math.isfinite(scale):
        raise InputError(f'scale must be a positive number, got {cfg.scale!r}')
    meta = load_json(rig_file, 'COLMAP rig file')
    if not isinstance(meta, dict):
        raise InputError(f'{rig_file}: expected a JSON object, got {type(meta).__name__}')
    rig = parse_rig(meta, rig_file)
    listed = meta.get('images') or {}
    fps = meta.get('fps')
    if not isinstance(listed, dict):
        raise InputError(f'{rig_file}: "images" must be an object {{NAME: {{camera, frame, timestamp}}}}')
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0):
        raise InputError(f'{rig_file}: "fps" must be a positive number, got {fps!r}')
    cams_path, images_path = os.path.join(model_dir, 'cameras.txt'), os.path.join(model_dir, 'images.txt')
    cameras = read_cameras(cams_path)
    images, names = [], []
    for index, (where, cam_id, c2w, name) in enumerate(read_images(images_path)):
        names.append(name)
        if cam_id not in cameras:
            raise InputError(f'{where}: CAMERA_ID {cam_id} is not in {cams_path}')
        cam, frame, ts, token = _assign(name, listed, fps, rig_file, where)
        if cam not in rig:
            raise InputError(f'{where}: rig camera {cam!r} is not a camera of the rig {list(rig)} in {rig_file}')
        if token is not None and (not isinstance(token, str) or not token):
            raise InputError(f'{rig_file}: images[{name!r}]: "sample_token" must be a non-empty string')
        c2w = c2w.copy()
        c2w[:3, 3] *= scale
        k = cameras[cam_id]
        images.append(NerfstudioImage(index=index, camera=cam, frame=frame, timestamp_us=int(round(ts * 1e6)),
                                      img_path=rel_image_path(name, root, where), cam2global=c2w,
                                      cam2img=k.cam2img.copy(), width=k.width, height=k.height,
                                      sample_token=token, label=where))
    unknown = sorted(set(listed) - set(names))
    if unknown:
        logger.warning('%s: %d image(s) listed under "images" are not in %s (first: %s)', rig_file, len(unknown),
                       images_path, unknown[0])
    # the scale first: a model off in scale also puts each camera's implied ego away from the others'
    factor = _check_scale(group_samples(images, rig, images_path), rig, cfg.scale_tol, images_path)
    if factor is not None:
        logger.info('%s: camera baselines %.4f times the rig\'s (metric scale check passed)', images_path, factor)
    return infos_from_images(images, OrderedDict(rig), meta, root, cfg, images_path)


def create_colmap_infos(model_dir: str, rig_file: str, root: str, out_dir: str, extra_tag: str = 'shelfocc_colmap',
                        cfg: ColmapConverterConfig | None = None) -> dict:
    """Convert a COLMAP text model and write ``<out_dir>/<extra_tag>_infos_<split>.pkl`` (atomically);
    returns ``{split: path}``."""
    return write_infos(build_colmap_infos(model_dir, rig_file, root, cfg), out_dir, extra_tag, 'colmap', INFO_VERSION)
