"""Label-engine settings from a config file and ``--cfg-options``, checked key by key before use.

Every value is checked against the field it sets (the type of the field's default in
:class:`~shelfocc.labelgen.config.EngineConfig`), so ``conf_filter.min_points=abc`` is refused as
``--cfg-options: conf_filter.min_points must be an integer, got 'abc' (str)`` instead of failing later
inside a comparison, and an unknown key is named as it was typed. Errors are ``ValueError``.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from shelfocc.fileio.pyconfig import run_config_file
from shelfocc.labelgen.config import EngineConfig, build_config, read_config_file

_KIND = {bool: 'true or false', int: 'an integer', float: 'a number', str: 'a string',
         tuple: 'a list', list: 'a list', dict: 'a dict'}


def _expected(default: Any, annotation: str) -> tuple[str, tuple]:
    """``(description, accepted types)`` of a field from its default (and annotation when None)."""
    if default is None:
        types: tuple = ()
        for name, t in (('float', (int, float)), ('int', (int,)), ('str', (str,)), ('tuple', (list, tuple)),
                        ('dict', (dict,))):
            if name in str(annotation):
                types += t
        return ('a number or None' if float in types else 'a value or None'), types + (type(None),)
    optional = 'None' in str(annotation)  # a field that also takes None (``int | None``) whatever its default
    for t in (bool, int, float, str, tuple, list, dict):
        if isinstance(default, t):
            accepted = {bool: (bool,), int: (int,), float: (int, float), str: (str,), tuple: (list, tuple),
                        list: (list, tuple), dict: (dict,)}[t]
            return (_KIND[t] + ' or None', accepted + (type(None),)) if optional else (_KIND[t], accepted)
    return type(default).__name__, (type(default),)


def check_engine_values(values: dict, where: str = '--cfg-options', node: Any = None, path: str = '') -> None:
    """Raise ``ValueError`` naming ``where`` and the dotted key for an unknown key or a value of the
    wrong type for its field; nested dicts are checked section by section."""
    node = EngineConfig() if node is None else node
    if not isinstance(values, dict):
        raise ValueError(f'{where}: {path.rstrip(".") or "the config"} must be a dict of settings, '
                         f'got {values!r} ({type(values).__name__})')
    fields = {f.name: f for f in dataclasses.fields(node)}
    for key, val in values.items():
        dotted = f'{path}{key}'
        if key not in fields:
            scope = f'of {path.rstrip(".")}' if path else 'at the top level'
            raise ValueError(f'{where}: unknown config key {dotted}; known keys {scope}: {", ".join(fields)}')
        cur = getattr(node, key)
        if dataclasses.is_dataclass(cur):
            if not isinstance(val, dict):
                names = [f.name for f in dataclasses.fields(cur)]
                raise ValueError(f'{where}: {dotted} is a section ({", ".join(names)}); set its keys, '
                                 f'e.g. {dotted}.{names[0]}=...')
            check_engine_values(val, where, cur, f'{dotted}.')
            continue
        desc, accepted = _expected(cur, fields[key].type)
        ok = isinstance(val, accepted) and not (isinstance(val, bool) and bool not in accepted)
        if not ok:
            raise ValueError(f'{where}: {dotted} must be {desc}, got {val!r} ({type(val).__name__})')


def read_engine_config_file(path: str) -> dict:
    """:func:`~shelfocc.labelgen.config.read_config_file` with every way a config file can fail named
    as an :class:`~shelfocc.fileio.InputError` ``<path>: ...``: missing, a directory or unreadable,
    not UTF-8, a syntax error (with its line), an exception while it runs.

    A config file is Python and runs when it is read (as mmengine's do): use only files you trust.
    """
    return run_config_file(path, read_config_file, 'engine config file')


def engine_config_from(config_file: str | None = None, overrides: dict | None = None) -> EngineConfig:
    """:func:`~shelfocc.labelgen.config.build_config` after :func:`check_engine_values` on the file's
    values (read by :func:`read_engine_config_file`) and on ``overrides``."""
    if config_file:
        check_engine_values(read_engine_config_file(config_file), where=config_file)
    if overrides:
        check_engine_values(overrides)
    return build_config(config_file, overrides)
