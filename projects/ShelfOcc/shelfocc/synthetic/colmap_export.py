"""Export a scene of a synthetic root as a COLMAP text model plus a rig file (the "own cameras" input).

The synthetic infos hold OpenCV camera mounts (``cam2ego``) and per-camera ego poses; COLMAP wants
each image's **world-to-camera** rotation as a unit quaternion ``(qw, qx, qy, qz)`` and translation.
The quaternion is computed here from the rotation matrix (Shepperd's method: the largest of
``w, x, y, z`` first, for accuracy), the inverse of the converter's quaternion-to-matrix formula, so
a round trip through :mod:`shelfocc.converters.colmap` tests the converter rather than repeating it.
"""
from __future__ import annotations

import json
import os

import numpy as np

from shelfocc.fileio import atomic_path
from shelfocc.synthetic.nerfstudio_export import scene_frames


def matrix_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """``(4,)`` unit quaternion ``(w, x, y, z)``, ``w >= 0``, of a ``(3, 3)`` rotation matrix."""
    m = np.asarray(rot, dtype=np.float64)
    tr = np.trace(m)
    cands = (tr, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = (s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4)
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def export_colmap(info_file: str, out_dir: str, scene: str | None = None, rig_path: str | None = None,
                  with_tokens: bool = True) -> tuple[str, str]:
    """Write one scene of ``info_file`` as ``<out_dir>/{cameras,images,points3D}.txt`` and a rig file.

    Args:
        info_file: a synthetic (or any v2-style) info file; its ``img_path`` become the image ``NAME`` s.
        out_dir: the model folder.
        scene: the scene to export (default: the first one).
        rig_path: the rig file (default ``<out_dir>/rig.json``): ``rig`` (the first frame's
            ``cam2ego``), ``scene_name`` and, per image, ``camera``, ``frame`` (the keyframe index in
            time order), ``timestamp`` (s) and, with ``with_tokens``, ``sample_token``.

    Returns:
        ``(model folder, rig file)``. One COLMAP camera (PINHOLE) per distinct intrinsics and size.
    """
    scene, infos, rig = scene_frames(info_file, scene)
    cameras, cam_lines, img_lines, listed = {}, [], [], {}
    for k, info in enumerate(infos):
        for cam, ci in info['images'].items():
            km = np.asarray(ci['cam2img'], dtype=np.float64)
            key = (float(km[0, 0]), float(km[1, 1]), float(km[0, 2]), float(km[1, 2]), int(ci['width']),
                   int(ci['height']))
            if key not in cameras:
                cameras[key] = len(cameras) + 1
                fx, fy, cx, cy, w, h = key
                cam_lines.append(f'{cameras[key]} PINHOLE {w} {h} {fx!r} {fy!r} {cx!r} {cy!r}')
            c2w = np.asarray(ci.get('ego2global', info['ego2global']), dtype=np.float64) @ np.asarray(ci['cam2ego'])
            rot = c2w[:3, :3].T                              # world -> camera
            t = -rot @ c2w[:3, 3]
            q = matrix_to_quaternion(rot)
            vals = ' '.join(repr(float(v)) for v in (*q, *t))
            img_lines += [f'{len(img_lines) // 2 + 1} {vals} {cameras[key]} {ci["img_path"]}', '']
            entry = dict(camera=cam, frame=k, timestamp=int(ci.get('timestamp', info['timestamp'])) / 1e6)
            if with_tokens:
                entry['sample_token'] = info['token']
            listed[ci['img_path']] = entry
    header = '# written by shelfocc.synthetic.colmap_export\n'
    files = {'cameras.txt': '# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n' + '\n'.join(cam_lines) + '\n',
             'images.txt': ('# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n'
                            '# POINTS2D[] as (X, Y, POINT3D_ID)\n' + '\n'.join(img_lines) + '\n'),
             'points3D.txt': '# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[]\n'}
    for name, text in files.items():
        with atomic_path(os.path.join(out_dir, name), 'w') as f:
            f.write(header + text)
    rig_path = rig_path or os.path.join(out_dir, 'rig.json')
    with atomic_path(rig_path, 'w') as f:   # key order kept: the rig's first camera is the reference
        json.dump(dict(scene_name=scene, rig=rig, images=listed), f, indent=1)
    return out_dir, rig_path
