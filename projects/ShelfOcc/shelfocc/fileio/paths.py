"""The on-disk layout rules, each stated once.

* Occ3D labels: ``<root>/<scene_name>/<token>/labels.npz`` (:func:`label_path`); a label-set root
  written by the engine keeps them under ``<out_dir>/gts`` (:data:`LABELS_SUBDIR`), as an Occ3D
  dataset root does, and infos point at them with ``occ_path = gts/<scene>/<token>``
  (:func:`occ_rel_path`). :func:`find_label_files` lists the labels of a root.
* Foundation-model caches: image ``<rel>/<stem>.<ext>`` under the data root -> ``<cache
  root>/<rel>/<stem>.<cache ext>`` (:func:`cache_path`): ``.npz`` depth, ``.png`` semantics,
  ``.inst.png`` instance ids beside the semantics (optional).
"""
from __future__ import annotations

import os

from shelfocc.fileio.files import InputError

LABEL_FILE = 'labels.npz'
LABELS_SUBDIR = 'gts'
DEPTH_EXT = 'npz'
SEMANTIC_EXT = 'png'
#: instance-id map beside a class map: ``uint16`` PNG, one id per kept mask, 0 = none
INSTANCE_EXT = 'inst.png'


def label_dir(root: str, scene: str, token: str) -> str:
    """``<root>/<scene>/<token>``: the folder of one keyframe's Occ3D labels."""
    return os.path.join(root, str(scene), str(token))


def label_path(root: str, scene: str, token: str) -> str:
    """``<root>/<scene>/<token>/labels.npz``."""
    return os.path.join(label_dir(root, scene, token), LABEL_FILE)


def occ_rel_path(scene: str, token: str, subdir: str = LABELS_SUBDIR) -> str:
    """``gts/<scene>/<token>``: the ``occ_path`` an info carries, relative to its label-set root."""
    return os.path.join(subdir, str(scene), str(token))


def resolve_label_root(root: str) -> str:
    """``root/gts`` when it exists (an Occ3D dataset root or an engine output), else ``root``."""
    sub = os.path.join(root, LABELS_SUBDIR)
    return sub if os.path.isdir(sub) else root


def check_file_entry(path: str) -> None:
    """Raise :class:`InputError` when something other than a regular file stands at ``path`` (a
    directory, a dangling symbolic link); nothing there at all is not an error here."""
    if not os.path.lexists(path) or os.path.isfile(path):
        return
    what = 'a directory' if os.path.isdir(path) else \
        'a dangling symbolic link' if os.path.islink(path) else 'not a regular file'
    raise InputError(f'{path}: {what} where a file should be')


def find_label_files(root: str, bad: dict | None = None) -> dict:
    """``{(scene_name, token): path}`` of every ``<root>/<scene>/<token>/labels.npz``
    (``root/gts`` when it exists, :func:`resolve_label_root`).

    Raises :class:`InputError` when the root is missing or holds no label file, or when a directory
    or a dangling symbolic link stands where a ``labels.npz`` should be; with ``bad`` (a dict) such
    an entry goes there instead, ``{(scene, token): message}``, and the listing goes on.
    """
    if not os.path.isdir(root):
        raise InputError(f'{root}: label root not found')
    base = resolve_label_root(root)
    out = {}
    for scene in sorted(os.listdir(base)):
        if not os.path.isdir(os.path.join(base, scene)):
            continue
        for token in sorted(os.listdir(os.path.join(base, scene))):
            path = label_path(base, scene, token)
            try:
                check_file_entry(path)
            except InputError as e:
                if bad is None:
                    raise
                bad[(scene, token)] = str(e)
            if os.path.isfile(path):
                out[(scene, token)] = path
    if not out and not bad:
        raise InputError(f'{root}: no <scene>/<token>/{LABEL_FILE} files found (looked in {base})')
    return out


def cache_path(root: str, rel: str, ext: str) -> str:
    """``<root>/<rel without extension>.<ext>`` (``ext`` with or without its dot)."""
    return os.path.join(root, os.path.splitext(rel)[0] + '.' + ext.lstrip('.'))
