"""The open-vocabulary prompt table: Grounding DINO prompts -> Occ3D class ids.

Kept as data (``shelfocc/data/vocabulary.json``, editable) and validated at load: every class is an
Occ3D semantic class (0..16, not ``free``), every prompt is lower-case text without ``.`` (the
Grounding DINO phrase separator), no prompt maps to two classes, and background prompts
(``sky``) are never class prompts.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from shelfocc.core.classes import CLASS_TO_ID, FREE, OCC3D_CLASSES
from shelfocc.fileio import InputError, load_json

DEFAULT_VOCABULARY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                  'data', 'vocabulary.json')


@dataclass(frozen=True)
class Vocabulary:
    """A validated prompt table.

    Attributes:
        prompts: ``(K,)`` prompt strings in file order.
        class_ids: ``(K,) int64`` Occ3D id of each prompt.
        background: prompts whose boxes are discarded (``('sky',)``).
        source: the file it came from.
    """

    prompts: tuple
    class_ids: np.ndarray
    background: tuple = ('sky',)
    source: str = ''

    def class_of(self, prompt: str) -> int:
        return int(self.class_ids[self.prompts.index(prompt)])


def _check_prompt(p, where):
    if not isinstance(p, str) or not p.strip():
        raise InputError(f'{where}: prompts must be non-empty strings, got {p!r}')
    if p != p.strip().lower() or '.' in p:
        raise InputError(f'{where}: prompt {p!r} must be lower-case, trimmed and contain no "."')


def vocabulary_from_dict(data: dict, source: str = '<dict>') -> Vocabulary:
    """Validate a vocabulary mapping (the JSON file's content); raises :class:`InputError`."""
    if not isinstance(data, dict) or not isinstance(data.get('classes'), dict) or not data['classes']:
        raise InputError(f'{source}: needs a non-empty "classes" object (class name -> prompts)')
    background = data.get('background', ['sky'])
    if not isinstance(background, list) or not background:
        raise InputError(f'{source}: "background" must be a non-empty list (e.g. ["sky"])')
    for p in background:
        _check_prompt(p, f'{source} background')
    prompts, ids, owner = [], [], {}
    for name, plist in data['classes'].items():
        where = f'{source} class {name!r}'
        if name not in CLASS_TO_ID or CLASS_TO_ID[name] == FREE:
            raise InputError(f'{where}: not an Occ3D semantic class ({", ".join(OCC3D_CLASSES[:FREE])})')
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
            ids.append(CLASS_TO_ID[name])
    return Vocabulary(tuple(prompts), np.array(ids, dtype=np.int64), tuple(background), source)


def load_vocabulary(path: str | None = None) -> Vocabulary:
    """Load and validate a vocabulary JSON file (default: the paper's, shipped with the package)."""
    path = path or DEFAULT_VOCABULARY
    return vocabulary_from_dict(load_json(path, 'vocabulary file'), path)
