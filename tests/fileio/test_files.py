"""fileio.files: file modes follow the umask like a plain open, strict JSON, depth-file messages."""
import json
import os
import stat

import numpy as np
import pytest

from shelfocc.fileio import InputError, load_depth, save_labels, write_bytes, write_json, write_pickle
from shelfocc.fileio.files import current_umask

pytestmark = pytest.mark.skipif(os.name != 'posix', reason='POSIX file modes')


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize('umask', [0o022, 0o002, 0o077, 0o027])
def test_regression_atomic_writes_honour_the_umask(tmp_path, umask):
    """mkstemp makes 0600 files whatever the umask; every writer must give what open() gives."""
    old = os.umask(umask)
    try:
        assert current_umask() == umask
        plain = tmp_path / 'plain.txt'
        with open(plain, 'w') as f:                  # the reference: what a normal open creates
            f.write('x')
        sem = np.full((4, 4, 2), 17, np.uint8)
        paths = [tmp_path / 'a.bin', tmp_path / 'b.json', tmp_path / 'c.pkl',
                 tmp_path / 'gts' / 's' / 't' / 'labels.npz']
        write_bytes(str(paths[0]), b'data')
        write_json(str(paths[1]), {'a': 1})
        write_pickle(str(paths[2]), [1, 2])
        save_labels(str(paths[3]), sem, np.ones_like(sem), np.ones_like(sem))
    finally:
        os.umask(old)
    expect = 0o666 & ~umask
    assert _mode(plain) == expect
    for p in paths:
        assert _mode(p) == expect, f'{p.name}: {oct(_mode(p))} != {oct(expect)}'
    assert not [p for p in tmp_path.rglob('.*.tmp')]            # no temporary file left behind


def test_write_json_is_strict(tmp_path):
    path = tmp_path / 'x.json'
    write_json(str(path), {'a': float('nan'), 'b': [1.5, float('inf'), np.float32('nan')],
                           'c': np.array([1.0, np.nan]), 'd': np.int64(3), 'e': (1, -float('inf'))})
    text = path.read_text()
    assert 'NaN' not in text and 'Infinity' not in text

    def strict(name):
        raise ValueError(f'non-strict JSON constant {name}')
    got = json.loads(text, parse_constant=strict)
    assert got == {'a': None, 'b': [1.5, None, None], 'c': [1.0, None], 'd': 3, 'e': [1, None]}


def test_depth_file_without_depth_names_the_file_once(tmp_path):
    path = tmp_path / 'd.npz'
    np.savez(path, conf=np.ones((2, 2), np.float32))
    with pytest.raises(InputError) as e:
        load_depth(str(path), where='scene-1 tok CAM_FRONT')
    msg = str(e.value)
    assert msg == f"scene-1 tok CAM_FRONT: {path}: no \"depth\" array (has ['conf'])"
    assert msg.count(str(path)) == 1


def _damaged(good: bytes, rng) -> dict:
    """Damaged copies of a good .npz: empty, cut at several offsets, random bytes, bit flips."""
    out = {'empty': b'', 'random': rng.bytes(len(good))}
    for frac in (0.01, 0.3, 0.7, 0.99):
        out[f'cut{frac}'] = good[:max(1, int(len(good) * frac))]
    for i in range(6):
        b = bytearray(good)
        j = int(rng.integers(0, len(b)))
        b[j] ^= 1 << int(rng.integers(0, 8))
        out[f'flip{i}@{j}'] = bytes(b)
    return out


@pytest.mark.parametrize('kind', ['depth', 'labels', 'prediction'])
def test_damaged_npz_files_give_a_named_error(tmp_path, kind):
    """Every damage a copy can do (issue 10: a depth file cut to 100 bytes crashed a run with
    zipfile.BadZipFile, an empty one with EOFError) gives an InputError naming the file."""
    import io

    from shelfocc.fileio import load_labels
    from shelfocc.scoring import load_prediction
    rng = np.random.default_rng(5)
    buf = io.BytesIO()
    if kind == 'depth':
        np.savez(buf, depth=rng.uniform(1, 50, (30, 40)).astype(np.float32))
        load = load_depth
    else:
        sem = rng.integers(0, 18, (200, 200, 16)).astype(np.uint8)
        np.savez_compressed(buf, semantics=sem, mask_camera=np.ones_like(sem), mask_lidar=np.ones_like(sem))
        load = load_labels if kind == 'labels' else load_prediction
    for name, data in _damaged(buf.getvalue(), rng).items():
        path = tmp_path / f'{name}.npz'
        path.write_bytes(data)
        try:
            load(str(path))
        except InputError as e:
            assert str(path) in str(e), (name, str(e))
        else:  # a flip in a byte nothing reads (zip padding) may leave a readable file
            assert name.startswith('flip'), f'{kind}: {name} was read without error'
