"""The open-vocabulary prompt table: Grounding DINO prompts -> class ids of a class list.

Kept as data (``shelfocc/data/vocabulary.json``, editable) and validated at load: the file names its
class list (``"class_list"``, a preset of :data:`shelfocc.core.classes.CLASS_SETS`; default
``occ3d-nuscenes``), every class is a non-free class of that list, every prompt is lower-case text
without ``.`` (the Grounding DINO phrase separator), no prompt maps to two classes, and background
prompts (``sky``) are never class prompts. A caller that knows the label engine's class list passes
it (``class_set``), and a vocabulary of another list is refused. Shipped:
``vocabulary.json`` (the paper's, Occ3D-nuScenes), ``vocabulary_occ3d-waymo.json`` and
``vocabulary_sscbench-kitti360.json``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from shelfocc.core.classes import CLASS_SETS, ClassSet
from shelfocc.fileio import InputError, load_json

DATA_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'data')
DEFAULT_VOCABULARY = os.path.join(DATA_DIR, 'vocabulary.json')
#: The shipped vocabulary of each class-list preset.
PRESET_VOCABULARIES = {'occ3d-nuscenes': DEFAULT_VOCABULARY,
                       'occ3d-waymo': os.path.join(DATA_DIR, 'vocabulary_occ3d-waymo.json'),
                       'sscbench-kitti360': os.path.join(DATA_DIR, 'vocabulary_sscbench-kitti360.json')}


@dataclass(frozen=True)
class Vocabulary:
    """A validated prompt table.

    Attributes:
        prompts: ``(K,)`` prompt strings in file order.
        class_ids: ``(K,) int64`` id of each prompt in the class list.
        background: prompts whose boxes are discarded (``('sky',)``).
        source: the file it came from.
        class_list: name of the class list the ids belong to.
    """

    prompts: tuple
    class_ids: np.ndarray
    background: tuple = ('sky',)
    source: str = ''
    class_list: str = 'occ3d-nuscenes'

    def class_of(self, prompt: str) -> int:
        return int(self.class_ids[self.prompts.index(prompt)])


def _check_prompt(p, where):
    if not isinstance(p, str) or not p.strip():
        raise InputError(f'{where}: prompts must be non-empty strings, got {p!r}')
    if p != p.strip().lower() or '.' in p:
        raise InputError(f'{where}: prompt {p!r} must be lower-case, trimmed and contain no "."')


def vocabulary_from_dict(data: dict, source: str = '<dict>', class_set: ClassSet | None = None) -> Vocabulary:
    """Validate a vocabulary mapping (the JSON file's content) against its class list and, when given,
    the configured ``class_set``; raises :class:`InputError` naming ``source``."""
    if not isinstance(data, dict) or not isinstance(data.get('classes'), dict) or not data['classes']:
        raise InputError(f'{source}: needs a non-empty "classes" object (class name -> prompts)')
    list_name = data.get('class_list', 'occ3d-nuscenes')
    if list_name not in CLASS_SETS:
        raise InputError(f'{source}: "class_list" {list_name!r} is not a class-list preset ({", ".join(CLASS_SETS)})')
    own = CLASS_SETS[list_name]
    if class_set is not None and class_set.names != own.names:
        raise InputError(f'{source}: its prompts map to the {list_name} class list, but the labels are configured '
                         f'for {class_set.name}; use a vocabulary of that list (class_list "{class_set.name}")')
    background = data.get('background', ['sky'])
    if not isinstance(background, list) or not background:
        raise InputError(f'{source}: "background" must be a non-empty list (e.g. ["sky"])')
    for p in background:
        _check_prompt(p, f'{source} background')
    prompts, ids, owner = [], [], {}
    for name, plist in data['classes'].items():
        where = f'{source} class {name!r}'
        if name not in own.semantic_names:
            raise InputError(f'{where}: not a semantic class of the {list_name} class list '
                             f'({", ".join(own.semantic_names)})')
        if not isinstance(plist, list) or not plist:
            raise InputError(f'{where}: prompts must be a non-empty list')
        for p in plist:
            _check_prompt(p, where)
            if p in background:
                raise InputError(f'{where}: {p!r} is a background prompt')
            if p in owner:
                raise InputError(f'{where}: prompt {p!r} already maps to class {owner[p]!r}')
            owner[p] = name
            prompts.append(p)
            ids.append(own.names.index(name))
    return Vocabulary(tuple(prompts), np.array(ids, dtype=np.int64), tuple(background), source, list_name)


def load_vocabulary(path: str | None = None, class_set: ClassSet | None = None) -> Vocabulary:
    """Load and validate a vocabulary JSON file (default: the shipped one of ``class_set``'s preset, the
    paper's without one); a vocabulary of another class list than ``class_set`` is refused."""
    if path is None:
        name = 'occ3d-nuscenes' if class_set is None else class_set.name
        if name not in PRESET_VOCABULARIES:
            raise InputError(f'no shipped vocabulary for the class list {name!r}; pass one')
        path = PRESET_VOCABULARIES[name]
    return vocabulary_from_dict(load_json(path, 'vocabulary file'), path, class_set)
