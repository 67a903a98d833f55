"""The fault catalogue: every kind of file the tools read, every damage done to it (issue 10).

A :class:`Case` names a *target* (a kind of file some tool reads: a depth cache ``.npz``, a semantic
PNG, an info pickle, a ``labels.npz`` given to ``tools/eval_labels.py``, an engine config, a cache or
output ``meta.json``, a status record, a checkpoint) and a *damage*. Damages are of three kinds:

* byte damages, pure functions ``bytes -> bytes`` (:data:`BYTE_DAMAGES`): truncation at several
  offsets, an empty file, random bytes of the same length, bit flips;
* content damages, pure functions returning a well-formed file with the wrong content
  (:data:`CONTENT_DAMAGES`, per target: wrong dtype, shape, key or class range);
* file-system damages (:data:`FS_DAMAGES`): a directory or a dangling symlink where the file
  should be, a file without read permission.

:func:`catalogue` lists the cases; :func:`damage_bytes` computes the damaged content of a case from
the good content (pure, deterministic: the seed is part of the case); :func:`apply` writes it (or
makes the directory, the link, the mode) in place of a file. What a tool must do with each case,
and the harness that runs the tools, are in :mod:`shelfocc.robustness.fault_harness`.
"""
from __future__ import annotations

import io
import os
import pickle
import shutil
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# ----------------------------------------------------------------------------- byte damages


def truncate(data: bytes, keep: float) -> bytes:
    """The first ``keep`` of ``data`` (a fraction in (0, 1); at least 1 byte, at most all but one)."""
    n = min(max(1, int(len(data) * keep)), max(0, len(data) - 1))
    return data[:n]


def random_bytes(data: bytes, seed: int) -> bytes:
    """Random bytes of the same length as ``data`` (at least 64)."""
    return np.random.default_rng(seed).integers(0, 256, max(64, len(data)), dtype=np.uint8).tobytes()


def bit_flips(data: bytes, seed: int, flips: int = 8) -> bytes:
    """``data`` with ``flips`` random bits inverted (positions drawn with ``seed``)."""
    buf = bytearray(data)
    rng = np.random.default_rng(seed)
    for pos in rng.choice(len(buf) * 8, min(flips, len(buf) * 8), replace=False):
        buf[pos // 8] ^= 1 << (pos % 8)
    return bytes(buf)


#: name -> (function of (good bytes, seed), whether every tool must detect it).
BYTE_DAMAGES: dict[str, tuple[Callable[[bytes, int], bytes], bool]] = {
    'truncate_16b': (lambda d, s: d[:16], True),
    'truncate_10pct': (lambda d, s: truncate(d, 0.1), True),
    'truncate_half': (lambda d, s: truncate(d, 0.5), True),
    'truncate_last_byte': (lambda d, s: d[:-1], True),
    'empty': (lambda d, s: b'', True),
    'random_bytes': (random_bytes, True),
    # a flip may land where the format carries no check (a zip comment, a PNG ancillary chunk, a
    # float's low bits): the file may stay valid, so a run that succeeds with valid output is correct
    'bit_flips': (bit_flips, False),
}

FS_DAMAGES = ('directory', 'dangling_symlink', 'unreadable')

# ----------------------------------------------------------------------------- content damages


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _png(img: np.ndarray) -> bytes:
    import cv2
    ok, buf = cv2.imencode('.png', img)
    if not ok:
        raise ValueError('PNG encoding failed')
    return buf.tobytes()


def _jpeg(img: np.ndarray) -> bytes:
    import cv2
    ok, buf = cv2.imencode('.jpg', img)
    if not ok:
        raise ValueError('JPEG encoding failed')
    return buf.tobytes()


def _read_npz(data: bytes) -> dict:
    with np.load(io.BytesIO(data)) as z:
        return {k: z[k] for k in z.files}


def _read_png(data: bytes) -> np.ndarray:
    import cv2
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def _depth(fn):
    return lambda data: _npz(**fn(_read_npz(data)))


def _labels(fn):
    return lambda data: _npz(**fn(_read_npz(data)))


def _info(fn):
    return lambda data: pickle.dumps(fn(pickle.loads(data)), protocol=4)  # noqa: S301 - our own fixture


def _info_edit(edit):
    def fn(obj):
        obj = {'metainfo': dict(obj.get('metainfo', {})), 'data_list': [dict(i) for i in obj['data_list']]}
        edit(obj['data_list'][-1])
        return obj
    return fn


def _drop(d: dict, key: str) -> dict:
    d = dict(d)
    d.pop(key)
    return d


def _json(edit):
    """A damage of a JSON file: ``edit`` changes the parsed object in place (or returns a new one)."""
    def fn(data: bytes) -> bytes:
        import json
        obj = json.loads(data)
        new = edit(obj)
        return json.dumps(obj if new is None else new).encode()
    return fn


def _last_row(edit):
    """``edit`` applied to the last record of a nuScenes table (a JSON list of records)."""
    def fn(rows):
        edit(rows[-1])
    return _json(fn)


def _last_frame(edit):
    """``edit`` applied to the last image entry of a nerfstudio ``transforms.json``."""
    def fn(meta):
        edit(meta['frames'][-1])
    return _json(fn)


def _odd_config(*lines: bytes):
    return lambda d: d + b'\n' + b'\n'.join(lines) + b'\n'


#: target kind -> {damage name: function good bytes -> damaged bytes}. Every one must be detected.
CONTENT_DAMAGES: dict[str, dict[str, Callable[[bytes], bytes]]] = {
    'depth': {
        'wrong_dtype': _depth(lambda a: dict(a, depth=a['depth'].astype(np.int32))),
        'wrong_shape': _depth(lambda a: dict(a, depth=np.stack([a['depth']] * 2, -1))),
        'wrong_key': _depth(lambda a: {'dist': a['depth']}),
        'conf_shape': _depth(lambda a: dict(a, conf=np.ones((3, 3), np.float32))),
        'wrong_size': _depth(lambda a: dict(a, depth=a['depth'][::2, ::2].copy())),
    },
    'semantics': {
        'wrong_dtype': lambda d: _png(_read_png(d).astype(np.uint16) * 257),
        'wrong_shape': lambda d: _png(np.stack([_read_png(d)] * 3, -1)),
        'class_range': lambda d: _png(np.where(_read_png(d) == 255, 255, 20).astype(np.uint8)),
        'wrong_size': lambda d: _png(_read_png(d)[::2, ::2].copy()),
    },
    'info': {
        'wrong_type': lambda d: pickle.dumps([1, 2, 3], protocol=4),
        'wrong_container': lambda d: pickle.dumps({'infos_v9': []}, protocol=4),
        'missing_key': _info(_info_edit(lambda i: i.pop('images'))),
        'wrong_shape': _info(_info_edit(lambda i: i.__setitem__('ego2global', np.eye(3).tolist()))),
        'wrong_value': _info(_info_edit(lambda i: i.__setitem__('timestamp', 'yesterday'))),
    },
    'labels': {
        'wrong_dtype': _labels(lambda a: dict(a, semantics=a['semantics'].astype(np.float32))),
        'wrong_shape': _labels(lambda a: {k: v[:100] for k, v in a.items()}),
        'wrong_key': _labels(lambda a: _drop(a, 'semantics')),
        'class_range': _labels(lambda a: dict(a, semantics=np.full_like(a['semantics'], 30))),
    },
    'engine_config': {
        'unknown_key': lambda d: d + b'\nno_such_section = dict(x=1)\n',
        'wrong_type': lambda d: d + b'\nvoting = dict(min_points="many")\n',
        'syntax_error': lambda d: d + b'\nvoting = dict(min_points=\n',
        'runtime_error': lambda d: d + b'\nvoting = dict(min_points=1 / 0)\n',
        'not_utf8': lambda d: b'\xff\xfe' + d,
    },
    'json': {
        'wrong_type': lambda d: b'[1, 2, 3]\n',
        'not_utf8': lambda d: b'\xff\xfe{"a": 1}',
    },
    # a raw nuScenes table (sample_data.json): a list of records referring to other tables
    'nus_table': {
        'wrong_type': lambda d: b'{"token": "x"}\n',
        'not_utf8': lambda d: b'\xff\xfe[]',
        'record_type': _json(lambda rows: rows.__setitem__(-1, [1, 2])),
        'missing_token': _last_row(lambda r: r.pop('token')),
        'missing_key': _last_row(lambda r: r.pop('calibrated_sensor_token')),
        'dangling_ref': _last_row(lambda r: r.__setitem__('calibrated_sensor_token', 'no-such-token')),
        'wrong_value': _last_row(lambda r: r.__setitem__('timestamp', 'yesterday')),
        'wrong_key_type': _last_row(lambda r: r.__setitem__('is_key_frame', {'yes': 1})),
    },
    # a nerfstudio transforms.json with ShelfOcc's rig keys
    'transforms': {
        'wrong_type': lambda d: b'[1, 2, 3]\n',
        'not_utf8': lambda d: b'\xff\xfe{}',
        'missing_key': _json(lambda m: m.pop('frames')),
        'frames_type': _json(lambda m: m.__setitem__('frames', {'a': 1})),
        'frame_missing_key': _last_frame(lambda f: f.pop('transform_matrix')),
        'wrong_shape': _last_frame(lambda f: f.__setitem__('transform_matrix', [[1, 0, 0], [0, 1, 0], [0, 0, 1]])),
        'wrong_value': _last_frame(lambda f: f.__setitem__('fl_x', 'wide')),
        'nan_value': _last_frame(lambda f: f.__setitem__('transform_matrix', [[float('nan')] * 4] * 4)),
        'odd_key': _last_frame(lambda f: f.__setitem__('camera', ['CAM_FRONT'])),
        'rig_type': _json(lambda m: m.__setitem__('rig', [1, 2])),
    },
    # a synthetic-data generator config (plain Python, key = value)
    'synthetic_config': {
        'unknown_key': _odd_config(b'no_such_key = 1'),
        'wrong_type': _odd_config(b'num_frames = "many"'),
        'wrong_value': _odd_config(b'image_hw = (4, 4)'),
        'wrong_shape': _odd_config(b'image_hw = 120'),
        'fm_unknown_key': _odd_config(b'fm = dict(no_such_key=1)'),
        'syntax_error': _odd_config(b'num_frames = ('),
        'runtime_error': _odd_config(b'num_frames = 1 / 0'),
        'not_utf8': lambda d: b'\xff\xfe' + d,
    },
    # a camera image (JPEG) read by the foundation models
    'image': {
        'wrong_size': lambda d: _jpeg(_read_png(d)[::2, ::2].copy()),
    },
    'checkpoint': {
        'not_a_checkpoint': lambda d: _npz(x=np.zeros(3)),
    },
}


def content_damage_names(kind: str) -> list:
    return sorted(CONTENT_DAMAGES.get(kind, {}))


# ----------------------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class Target:
    """A kind of input file and the tool that reads it.

    Attributes:
        name: catalogue name (``depth``, ``semantics``, ``info``, ...).
        kind: its content-damage family (:data:`CONTENT_DAMAGES` key).
        tool: the tool run on it (``tools/<tool>.py``).
        role: ``scene`` (one scene's input: that scene fails, the run goes on, exit 1), ``item`` (one
            frame's or image's input of a tool without scenes: that item fails, named, the others are
            done, exit 1), ``refuse``
            (the whole run is refused before any work, exit 2), ``redo`` (an output of an earlier
            run: a damaged one must not be trusted; the run redoes its scene, exit 0).
        doc: one line for the report.
        may_pass: damages that can leave a valid file of this kind (a truncated Python config that
            ends at a comment, a JSON file without its final newline): a clean run is correct too.
    """
    name: str
    kind: str
    tool: str
    role: str
    doc: str
    may_pass: tuple = ()


#: Truncations of a Python config may end at a line boundary: the rest is a valid config.
TRUNCATIONS = ('truncate_16b', 'truncate_10pct', 'truncate_half', 'truncate_last_byte')

TARGETS: dict[str, Target] = {t.name: t for t in (
    Target('depth', 'depth', 'create_shelfocc_labels', 'scene', 'depth + confidence cache .npz of one image'),
    Target('semantics', 'semantics', 'create_shelfocc_labels', 'scene', 'semantic cache PNG of one image'),
    Target('info', 'info', 'create_shelfocc_labels', 'refuse', 'info pickle given to the label tool'),
    Target('info_quality', 'info', 'estimate_label_quality', 'refuse',
           'info pickle given to tools/estimate_label_quality.py'),
    Target('engine_config', 'engine_config', 'create_shelfocc_labels', 'refuse', 'engine config file (--config)',
           may_pass=('truncate_16b', 'truncate_10pct', 'truncate_half', 'truncate_last_byte', 'empty')),
    Target('pred_labels', 'labels', 'eval_labels', 'refuse', 'predicted labels.npz given to tools/eval_labels.py'),
    Target('gt_labels', 'labels', 'eval_labels', 'refuse', 'GT labels.npz given to tools/eval_labels.py'),
    Target('quality_labels', 'labels', 'estimate_label_quality', 'refuse',
           'labels.npz given to tools/estimate_label_quality.py'),
    Target('out_meta', 'json', 'create_shelfocc_labels', 'refuse', 'meta.json of an earlier run in --out-dir',
           may_pass=('truncate_last_byte',)),
    Target('status', 'json', 'create_shelfocc_labels', 'redo', 'status/<scene>.json of an earlier run'),
    Target('out_labels', 'labels', 'create_shelfocc_labels', 'redo', 'labels.npz of an earlier (finished) run'),
    Target('cache_meta', 'json', 'run_foundation_models', 'refuse',
           'meta.json of a depth cache root (tools/run_foundation_models.py depth)', may_pass=('truncate_last_byte',)),
    Target('checkpoint', 'checkpoint', 'test', 'refuse', 'checkpoint given to tools/test.py'),
    Target('nus_table', 'nus_table', 'create_data', 'refuse',
           'raw nuScenes table (sample_data.json) given to tools/create_data.py nuscenes',
           may_pass=('truncate_last_byte',)),
    Target('transforms', 'transforms', 'create_data', 'refuse',
           'nerfstudio transforms.json given to tools/create_data.py nerfstudio', may_pass=('truncate_last_byte',)),
    Target('check_info', 'info', 'check_data', 'refuse', 'info pickle given to tools/check_data.py'),
    Target('vis_labels', 'labels', 'visualize_labels', 'item', 'labels.npz given to tools/visualize_labels.py'),
    Target('synthetic_config', 'synthetic_config', 'make_synthetic', 'refuse',
           'config given to tools/make_synthetic.py', may_pass=TRUNCATIONS),
    Target('demo_config', 'synthetic_config', 'demo', 'refuse', 'generator config given to tools/demo.py',
           may_pass=TRUNCATIONS),
    Target('image', 'image', 'run_foundation_models', 'item',
           'camera JPEG read by tools/run_foundation_models.py depth'),
)}

#: ``--cfg-options`` damages (target ``cfg_options``): the message must name the option as typed.
CLI_OPTION_CASES = {
    'cfg_unknown_key': ['--cfg-options', 'voting.no_such_key=1'],
    'cfg_wrong_type': ['--cfg-options', 'voting.min_points=many'],
    'cfg_not_key_value': ['--cfg-options', 'voting.min_points'],
    'cfg_section_as_value': ['--cfg-options', 'voting=3'],
}


@dataclass(frozen=True)
class Case:
    """One entry of the catalogue: ``damage`` done to the file of ``target`` (with ``seed``)."""
    target: str
    damage: str
    seed: int = 0

    @property
    def name(self) -> str:
        return f'{self.target}/{self.damage}' + (f'#{self.seed}' if self.damage == 'bit_flips' else '')

    @property
    def must_detect(self) -> bool:
        """Whether the damage always breaks the file's contract (bit flips may leave it valid)."""
        if self.damage in getattr(TARGETS.get(self.target), 'may_pass', ()):
            return False
        if self.damage in BYTE_DAMAGES:
            return BYTE_DAMAGES[self.damage][1]
        return True


def catalogue(targets: list | None = None, flip_seeds: int = 3) -> list:
    """Every case: each target x (byte damages, its content damages, file-system damages), bit flips
    with ``flip_seeds`` seeds; plus the ``--cfg-options`` cases (target ``cfg_options``)."""
    out = []
    for name in targets or list(TARGETS):
        if name == 'cfg_options':
            out += [Case('cfg_options', d) for d in CLI_OPTION_CASES]
            continue
        t = TARGETS[name]
        for d in BYTE_DAMAGES:
            seeds = range(flip_seeds) if d == 'bit_flips' else (0,)
            out += [Case(name, d, s) for s in seeds]
        out += [Case(name, d) for d in content_damage_names(t.kind)]
        out += [Case(name, d) for d in FS_DAMAGES]
    if targets is None:
        out += [Case('cfg_options', d) for d in CLI_OPTION_CASES]
    return out


def damage_bytes(case: Case, good: bytes) -> bytes:
    """The damaged content of ``case`` made from the good content (byte and content damages only)."""
    if case.damage in BYTE_DAMAGES:
        return BYTE_DAMAGES[case.damage][0](good, case.seed)
    return CONTENT_DAMAGES[TARGETS[case.target].kind][case.damage](good)


def apply(case: Case, path: str) -> str | None:
    """Damage the file at ``path`` in place as ``case`` says.

    Returns None, or for ``unreadable`` a reason the case cannot be made here (a process that can
    read a mode-000 file, e.g. root: the case is not applicable, not passed).
    """
    if case.damage == 'directory':
        os.remove(path)
        os.makedirs(path)
        return None
    if case.damage == 'dangling_symlink':
        os.remove(path)
        os.symlink(path + '.gone', path)
        return None
    if case.damage == 'unreadable':
        os.chmod(path, 0)
        try:
            with open(path, 'rb') as f:
                f.read(1)
        except PermissionError:
            return None
        os.chmod(path, 0o644)
        return f'this process (uid {os.geteuid()}) reads a mode-000 file: permissions do not stop it'
    with open(path, 'rb') as f:
        good = f.read()
    bad = damage_bytes(case, good)
    with open(path, 'wb') as f:
        f.write(bad)
    return None


def restore(path: str, good: bytes) -> None:
    """Put the good file back at ``path`` (whatever :func:`apply` left there)."""
    if os.path.islink(path):
        os.remove(path)
    elif os.path.isdir(path):
        shutil.rmtree(path)
    elif os.path.exists(path):
        os.chmod(path, 0o644)
    with open(path, 'wb') as f:
        f.write(good)
