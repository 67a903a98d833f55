"""Export a scene of a synthetic root as a nerfstudio ``transforms.json`` (the "own cameras" input).

The synthetic infos hold OpenCV camera mounts (``cam2ego``) and per-camera ego poses; nerfstudio
wants each image's camera-to-world matrix with OpenGL camera axes (x right, y up, z back). The
axis change is written out here column by column (the OpenCV camera's y and z axes, seen in the
world, are negated), independently of the converter's constant, so a round trip through
:mod:`shelfocc.converters.nerfstudio` tests the converter rather than repeating it.
"""
from __future__ import annotations

import json
import os

import numpy as np

from shelfocc.fileio import atomic_path
from shelfocc.fileio.infos import load_infos


def opencv_to_opengl_c2w(cam2world: np.ndarray) -> np.ndarray:
    """``(4, 4)`` camera-to-world with OpenGL camera axes from one with OpenCV axes.

    Column ``j`` of the rotation is camera axis ``j`` in the world: OpenGL's x is OpenCV's x,
    OpenGL's y (up) is minus OpenCV's y (down), OpenGL's z (back) is minus OpenCV's z (forward).
    """
    out = np.array(cam2world, dtype=np.float64)
    out[:3, 1] = -out[:3, 1]
    out[:3, 2] = -out[:3, 2]
    return out


def scene_frames(info_file: str, scene: str | None = None) -> tuple[str, list, dict]:
    """One scene of ``info_file`` for the exporters: ``(scene name, its infos in time order, rig)``, the rig
    ``{camera: {'cam2ego': 4x4 list}}`` of its first frame; ``scene`` defaults to the file's first one."""
    _, infos = load_infos(info_file)
    scene = scene or infos[0]['scene_name']
    infos = sorted((i for i in infos if i['scene_name'] == scene), key=lambda i: i['timestamp'])
    if not infos:
        raise ValueError(f'{info_file}: no frames of scene {scene!r}')
    rig = {cam: dict(cam2ego=np.asarray(ci['cam2ego'], dtype=np.float64).tolist())
           for cam, ci in infos[0]['images'].items()}
    return scene, infos, rig


def export_scene(info_file: str, root: str, scene: str | None = None, out_path: str | None = None,
                 with_tokens: bool = True) -> str:
    """Write one scene of ``info_file`` as ``<root>/transforms.json`` (or ``out_path``).

    Args:
        info_file: a synthetic (or any v2-style) info file whose ``img_path`` are relative to ``root``.
        root: the data root; ``file_path`` entries are relative to it.
        scene: the scene to export (default: the first one).
        out_path: where to write (default ``<root>/transforms.json``).
        with_tokens: write each sample's ``sample_token`` (else the converter makes its own).

    Returns:
        The path written. Per image: ``file_path``, ``transform_matrix`` (4x4, OpenGL axes),
        ``fl_x``, ``fl_y``, ``cx``, ``cy``, ``w``, ``h``, ``camera``, ``timestamp`` (s), ``frame``;
        top level ``scene_name``, ``camera_model`` and ``rig`` (the first frame's ``cam2ego``).
    """
    scene, infos, rig = scene_frames(info_file, scene)
    frames = []
    for k, info in enumerate(infos):
        for cam, ci in info['images'].items():
            k_mat = np.asarray(ci['cam2img'], dtype=np.float64)
            c2w = np.asarray(ci.get('ego2global', info['ego2global']), dtype=np.float64) @ np.asarray(ci['cam2ego'])
            entry = dict(file_path=ci['img_path'], transform_matrix=opencv_to_opengl_c2w(c2w).tolist(),
                         fl_x=float(k_mat[0, 0]), fl_y=float(k_mat[1, 1]), cx=float(k_mat[0, 2]),
                         cy=float(k_mat[1, 2]), w=int(ci['width']), h=int(ci['height']), camera=cam,
                         timestamp=int(ci.get('timestamp', info['timestamp'])) / 1e6, frame=k)
            if with_tokens:
                entry['sample_token'] = info['token']
            frames.append(entry)
    out_path = out_path or os.path.join(root, 'transforms.json')
    with atomic_path(out_path, 'w') as f:  # key order kept: the rig's first camera is the reference
        json.dump(dict(scene_name=scene, camera_model='PINHOLE', rig=rig, frames=frames), f, indent=1)
    return out_path
