"""Enumerating the images of an info file, and the cache layout.

Cache contract (read by the label engine): image ``<rel>/<stem>.<ext>`` under the data root ->
``<depth_root>/<rel>/<stem>.npz`` (``depth`` float32 z-depth metres, 0 invalid; optional ``conf``)
and ``<semantic_root>/<rel>/<stem>.png`` (uint8 Occ3D ids, 255 = no class). Both caches hold maps
at one resolution ``(h, w)`` = :func:`map_hw`; their intrinsics are
``core.geometry.scale_intrinsics(cam2img, w / W, h / H)`` for an image of ``(H, W)``.
"""
from __future__ import annotations

import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.fileio import InputError
from shelfocc.fileio.paths import cache_path  # noqa: F401  (the cache layout rule; imported from here too)
from shelfocc.foundation.base import ImageRecord

if TYPE_CHECKING:
    from shelfocc.fileio.infos import Frame


def load_info_list(info_file: str) -> list:
    """``data_list`` of an info pickle (:func:`shelfocc.fileio.infos.load_infos`)."""
    from shelfocc.fileio.infos import load_infos
    return load_infos(info_file)[1]


def image_records(infos: list, data_root: str = '', scenes: Iterable[str] | None = None,
                  cameras: Collection[str] | None = None, where: str = '',
                  img_prefix: str = 'samples/{cam}') -> list:
    """:class:`ImageRecord` of every camera of every frame: scene order, then timestamp, then camera.

    Infos are parsed by the label engine's own parser (``fileio.infos.group_scenes``), so the
    caches and the engine agree on paths and camera parameters by construction.

    Args:
        infos: info dicts (see ``converters.nuscenes_converter``).
        data_root: root of the relative image paths (read only for images without height/width).
        scenes: optional scene names to keep.
        cameras: optional camera names to keep.
        where: file name for error messages.
        img_prefix: folder of bare image file names (as the engine's ``inputs.img_prefix``).
    """
    from shelfocc.fileio.infos import group_scenes
    return frame_records(group_scenes(infos, data_root, img_prefix, where=where, scenes=scenes), cameras)


def frame_records(grouped: Mapping[str, list[Frame]], cameras: Collection[str] | None = None) -> list:
    """:class:`ImageRecord` of every camera of already parsed frames, ``{scene: [Frame, ...]}``
    (:func:`shelfocc.fileio.infos.group_scenes`), in that order; ``cameras``: names to keep."""
    out = []
    for scene, frames in grouped.items():
        for frame in frames:
            for cam in frame.cameras:
                if cameras is not None and cam.name not in cameras:
                    continue
                h, w = cam.image_hw()
                ci = frame.info['images'][cam.name]
                out.append(ImageRecord(
                    rel=cam.rel_path.replace(os.sep, '/'), scene=scene, token=frame.token,
                    camera=cam.name, timestamp=int(ci.get('timestamp', frame.timestamp)),
                    cam2img=np.asarray(cam.cam2img, dtype=np.float64),
                    cam2global=np.asarray(cam.cam2global, dtype=np.float64), height=int(h), width=int(w)))
    return out


def scenes_of(infos: list) -> list:
    """Scene names in first-appearance order (the order of :func:`~shelfocc.core.sequences.group_by_scene`)."""
    from shelfocc.core.sequences import group_by_scene
    return list(group_by_scene(infos, time=None))


def map_hw(height: int, width: int, map_size: Sequence[int] | None = None, map_scale: float = 0.5) -> tuple:
    """Cache map size ``(h, w)`` for an image of ``(height, width)``.

    ``map_size = (h, w)`` wins; otherwise ``round(height * map_scale), round(width * map_scale)``.
    """
    if map_size is not None:
        h, w = (int(v) for v in map_size)
    else:
        if not 0 < map_scale <= 4:
            raise ValueError(f'map_scale must be in (0, 4], got {map_scale}')
        h, w = int(round(height * map_scale)), int(round(width * map_scale))
    if h < 1 or w < 1:
        raise ValueError(f'map size must be positive, got {(h, w)}')
    return h, w


def map_intrinsics(rec: ImageRecord, out_hw: tuple) -> np.ndarray:
    """``(3, 3)`` intrinsics of ``rec`` at the cache resolution ``out_hw``."""
    from shelfocc.core.geometry import scale_intrinsics
    return scale_intrinsics(rec.cam2img, out_hw[1] / rec.width, out_hw[0] / rec.height)


def read_rgb(data_root: str, rec: ImageRecord) -> np.ndarray:
    """``(H, W, 3) uint8`` RGB image of ``rec``; checks that a JPEG is whole (a decoder fills a cut-off
    one with grey without an error) and its size against the info. Raises :class:`InputError` naming
    the file, the frame and the camera."""
    import cv2

    from shelfocc.fileio.integrity import jpeg_problem
    path = os.path.join(data_root, rec.rel)
    where = f'(frame {rec.token} {rec.camera})'
    try:
        with open(path, 'rb') as f:
            data = f.read()
    except OSError as e:
        what = 'image not found' if isinstance(e, FileNotFoundError) else f'cannot read the image ({e.strerror or e})'
        raise InputError(f'{path}: {what} {where}') from None
    if os.path.splitext(path)[1].lower() in ('.jpg', '.jpeg') and data[:2] == b'\xff\xd8':
        why = jpeg_problem(data)
        if why:
            raise InputError(f'{path}: {why} {where}')
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
    if img is None:
        raise InputError(f'{path}: not a readable image {where}')
    if img.shape[:2] != (rec.height, rec.width):
        raise InputError(f'{path}: image is {img.shape[1]}x{img.shape[0]}, info says '
                         f'{rec.width}x{rec.height} (frame {rec.token} {rec.camera})')
    return np.ascontiguousarray(img[:, :, ::-1])
