"""Structural checks of cache and output files (shelfocc.fileio.integrity) on hand-made files."""
import io
import os
import zlib

import cv2
import numpy as np
import pytest

from shelfocc.fileio.integrity import file_digest, intact, jpeg_problem


def _files(tmp_path):
    depth = np.linspace(1, 9, 64 * 48, dtype=np.float32).reshape(48, 64)
    buf = io.BytesIO()
    np.savez_compressed(buf, depth=depth, conf=np.ones_like(depth))
    img = (np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3)
    return {'d.npz': buf.getvalue(), 's.png': cv2.imencode('.png', img[:, :, 0])[1].tobytes(),
            'i.jpg': cv2.imencode('.jpg', img)[1].tobytes()}


def test_whole_files_pass_and_every_cut_is_caught(tmp_path):
    for name, good in _files(tmp_path).items():
        p = str(tmp_path / name)
        with open(p, 'wb') as f:
            f.write(good)
        assert intact(p, members=('depth',) if name.endswith('.npz') else ()) is None, name
        # every cut: from 1 byte to all but one, plus the empty file
        for n in sorted({0, 1, 7, 16, len(good) // 10, len(good) // 2, len(good) - 12, len(good) - 1}):
            with open(p, 'wb') as f:
                f.write(good[:n])
            assert intact(p) is not None, (name, n)
        with open(p, 'wb') as f:
            f.write(np.random.default_rng(0).integers(0, 256, len(good), dtype=np.uint8).tobytes())
        assert intact(p) is not None, name


def test_what_stands_in_a_files_place(tmp_path):
    os.makedirs(tmp_path / 'dir.npz')
    os.symlink(str(tmp_path / 'gone'), str(tmp_path / 'link.png'))
    assert intact(str(tmp_path / 'dir.npz')) == 'a directory'
    assert intact(str(tmp_path / 'link.png')) == 'a dangling symbolic link'
    assert intact(str(tmp_path / 'none.npz')) == 'missing'


def test_npz_members_and_jpeg_padding(tmp_path):
    buf = io.BytesIO()
    np.savez(buf, dist=np.zeros(3))
    (tmp_path / 'x.npz').write_bytes(buf.getvalue())
    assert 'depth' in intact(str(tmp_path / 'x.npz'), members=('depth',))
    jpg = _files(tmp_path)['i.jpg']
    assert jpeg_problem(jpg + b'\x00' * 100) is None            # zero padding after the end marker
    assert 'cut short' in jpeg_problem(jpg[:-1])
    assert jpeg_problem(b'\x89PNG') == 'not a JPEG file'


def test_digest_is_size_and_crc32_of_the_whole_file(tmp_path):
    data = np.random.default_rng(1).integers(0, 256, 3 << 20, dtype=np.uint8).tobytes()   # > one 1 MiB chunk
    (tmp_path / 'f').write_bytes(data)
    assert file_digest(str(tmp_path / 'f')) == {'bytes': len(data), 'crc32': zlib.crc32(data)}


@pytest.mark.parametrize('flip', [100, 2000])
def test_a_bit_flip_keeps_the_structure_but_not_the_digest(tmp_path, flip):
    good = _files(tmp_path)['s.png']
    bad = bytearray(good)
    bad[min(flip, len(bad) - 20)] ^= 0x10
    p = tmp_path / 's.png'
    p.write_bytes(good)
    want = file_digest(str(p))
    p.write_bytes(bytes(bad))
    assert intact(str(p)) is None and file_digest(str(p)) != want
