"""Reading the raw nuScenes tables: through nuscenes-devkit when possible, else a small reader.

The devkit's ``NuScenes`` needs all 13 tables (``log``, ``map``, ``visibility``, ``attribute`` too)
and loads every one into memory. Partial extracts (and the converter tests) lack some of them, so
:class:`TableReader` reads just the JSON tables the converter needs and offers the slice of the
devkit API that :mod:`shelfocc.converters.nuscenes_converter` uses: ``get(table, token)``, the
``scene`` / ``sample`` lists, ``sample['data'][channel]`` for keyframes and
``sample_data['channel']``.
"""
from __future__ import annotations

import logging
import os
from typing import TYPE_CHECKING

from shelfocc.fileio import InputError, load_json

if TYPE_CHECKING:
    from nuscenes.nuscenes import NuScenes

logger = logging.getLogger(__name__)

#: Tables the converter reads.
CONVERTER_TABLES = ('scene', 'sample', 'sample_data', 'calibrated_sensor', 'ego_pose', 'sensor')
#: Fields the converter reads from each table and the JSON types they must have (``int`` excludes
#: ``bool``; ``list`` fields are checked for numbers by the converter).
FIELDS = {
    'scene': {'token': str, 'name': str, 'first_sample_token': str},
    'sample': {'token': str, 'timestamp': int, 'prev': str, 'next': str},
    'sample_data': {'token': str, 'sample_token': str, 'ego_pose_token': str, 'calibrated_sensor_token': str,
                    'timestamp': int, 'is_key_frame': bool, 'filename': str, 'prev': str, 'height': int,
                    'width': int},
    'calibrated_sensor': {'token': str, 'sensor_token': str, 'translation': list, 'rotation': list},
    'ego_pose': {'token': str, 'translation': list, 'rotation': list},
    'sensor': {'token': str, 'channel': str, 'modality': str},
}

#: Tables ``nuscenes.NuScenes`` insists on.
DEVKIT_TABLES = ('category', 'attribute', 'visibility', 'instance', 'sensor', 'calibrated_sensor',
                 'ego_pose', 'log', 'scene', 'sample', 'sample_data', 'sample_annotation', 'map')


class TableReader:
    """Minimal, read-only access to raw nuScenes JSON tables.

    Args:
        table_dir: folder holding ``<table>.json`` (``<root>/<version>`` in a full download).
        tables: names of the tables to load.
    """

    def __init__(self, table_dir: str, tables=CONVERTER_TABLES):
        self.table_dir = table_dir
        self._tables = {}
        self._index = {}
        for name in tables:
            path = os.path.join(table_dir, f'{name}.json')
            rows = load_json(path, f'nuScenes table {name!r}')
            if not isinstance(rows, list):
                raise InputError(f'{path}: expected a JSON list of records')
            check_records(rows, FIELDS.get(name, {'token': str}), path)
            self._tables[name] = rows
            self._index[name] = {r['token']: i for i, r in enumerate(rows)}
        self._make_reverse_index()

    def __getattr__(self, name):
        tables = self.__dict__.get('_tables', {})
        if name in tables:
            return tables[name]
        raise AttributeError(name)

    def get(self, table: str, token: str, where: str = '') -> dict:
        """The record ``token`` of ``table``; raises :class:`InputError` naming both (and ``where``, the
        record that refers to it) if absent."""
        try:
            return self._tables[table][self._index[table][token]]
        except KeyError:
            raise InputError(f'{where or self.table_dir}: no {table!r} record with token {token!r}') from None

    def _make_reverse_index(self):
        # As the devkit does: sample_data gets its channel, samples get their keyframe data tokens.
        if 'sample_data' not in self._tables:
            return
        for s in self._tables.get('sample', []):
            s['data'] = {}
        sd_path = os.path.join(self.table_dir, 'sample_data.json')
        for sd in self._tables['sample_data']:
            cs = self.get('calibrated_sensor', sd['calibrated_sensor_token'], where=f'{sd_path}: record {sd["token"]}')
            sensor = self.get('sensor', cs['sensor_token'])
            sd['channel'] = sensor['channel']
            sd['sensor_modality'] = sensor['modality']
            if sd['is_key_frame'] and 'sample' in self._tables:
                self.get('sample', sd['sample_token'])['data'][sensor['channel']] = sd['token']


JSON_TYPES = {str: 'a string', int: 'an integer', bool: 'true or false', list: 'an array'}


def check_records(rows: list, fields: dict, path: str) -> None:
    """Raise :class:`InputError` naming ``path`` and the record when a row of a table is not an object
    or lacks one of ``fields`` ({name: JSON type}) or holds another type there."""
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise InputError(f'{path}: record {i} is a JSON {type(row).__name__}, not an object')
        for key, typ in fields.items():
            if key not in row:
                raise InputError(f'{path}: record {i} ({row.get("token", "no token")}): missing key {key!r}')
            val = row[key]
            if not isinstance(val, typ) or (typ is int and isinstance(val, bool)):
                raise InputError(f'{path}: record {i} ({row.get("token", "no token")}): {key} must be '
                                 f'{JSON_TYPES[typ]}, got {val!r}')


def find_table_dir(root_path: str, version: str, table_dir: str | None = None) -> str:
    """``table_dir`` if given, else ``<root_path>/<version>``; raises if it holds no ``scene.json``."""
    folder = table_dir or os.path.join(root_path, version)
    if not os.path.isfile(os.path.join(folder, 'scene.json')):
        raise InputError(f'{folder}: no nuScenes tables (scene.json) found; pass --table-dir '
                         f'if the tables are elsewhere')
    return folder


def load_tables(root_path: str, version: str, table_dir: str | None = None,
                use_devkit: bool | None = None) -> NuScenes | TableReader:
    """Open the nuScenes tables of ``version``.

    Args:
        root_path: nuScenes data root (``samples/``, ``sweeps/``, ``<version>/``).
        version: ``v1.0-trainval``, ``v1.0-mini`` or ``v1.0-test``.
        table_dir: folder of the JSON tables when not ``<root_path>/<version>``.
        use_devkit: ``True`` forces nuscenes-devkit, ``False`` the built-in reader; ``None`` uses
            the devkit when it is installed and every table it needs is present.

    Returns:
        A ``nuscenes.NuScenes`` or a :class:`TableReader` (same ``get`` / ``scene`` / ``sample`` API).
    """
    folder = find_table_dir(root_path, version, table_dir)
    complete = all(os.path.isfile(os.path.join(folder, f'{t}.json')) for t in DEVKIT_TABLES)
    standard = os.path.abspath(folder) == os.path.abspath(os.path.join(root_path, version))
    if use_devkit is None:
        try:
            import nuscenes  # noqa: F401
            have_devkit = True
        except ImportError:
            have_devkit = False
        use_devkit = have_devkit and complete and standard
    if use_devkit:
        if not standard:
            raise InputError(f'{folder}: nuscenes-devkit reads tables only from <root>/<version>')
        from nuscenes.nuscenes import NuScenes
        logger.info('reading %s with nuscenes-devkit', folder)
        return NuScenes(version=version, dataroot=root_path, verbose=False)
    missing = [t for t in DEVKIT_TABLES if not os.path.isfile(os.path.join(folder, f'{t}.json'))]
    logger.info('reading %s with the built-in table reader%s', folder,
                f' (devkit tables missing: {", ".join(missing)})' if missing else '')
    return TableReader(folder)
