"""Cheap checks that a file on disk is whole, for the skip checks of resumed runs.

A resumed run must not trust a cache or output file that an interrupted copy, a full disk or a
damaged disk left behind. Two levels:

* :func:`intact` (structure, reads a few bytes at each end of the file and the zip directory): a
  ``.npz`` opens as a zip whose members all lie inside the file (and holds the members named), a
  ``.png`` starts with the PNG signature and ends with its ``IEND`` chunk, a ``.jpg`` starts with
  the JPEG start-of-image marker and ends with its end-of-image marker. This catches truncation,
  empty files, random bytes, and a directory or a dangling link in a file's place; it does not catch
  bytes flipped inside the file.
* :func:`file_digest` (size and CRC-32 of the whole file): what a status record keeps of the files
  it vouches for; a file that no longer matches is not trusted (bit flips included).
"""
from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Iterable

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
PNG_IEND = b'\x00\x00\x00\x00IEND\xaeB`\x82'
JPEG_SOI, JPEG_EOI = b'\xff\xd8', b'\xff\xd9'


def _ends(path: str, n: int) -> tuple[bytes, bytes, int]:
    with open(path, 'rb') as f:
        head = f.read(n)
        size = os.fstat(f.fileno()).st_size
        f.seek(max(0, size - n))
        return head, f.read(n), size


def npz_problem(path: str, members: Iterable[str] = ()) -> str | None:
    """Why the ``.npz`` at ``path`` is not whole (None: it is): its zip directory must read, every
    member must lie inside the file, and each name of ``members`` (without ``.npy``) must be there."""
    try:
        size = os.path.getsize(path)
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as e:
        return f'not a whole .npz ({type(e).__name__}: {e})'
    names = {i.filename[:-4] if i.filename.endswith('.npy') else i.filename for i in infos}
    missing = [m for m in members if m not in names]
    if missing:
        return f'no {missing} array (has {sorted(names)})'
    for i in infos:
        if i.header_offset + 30 + len(i.filename) + i.compress_size > size:
            return f'member {i.filename} runs past the end of the file'
    return None


def png_problem(path: str) -> str | None:
    """Why the PNG at ``path`` is not whole: no PNG signature, or no ``IEND`` chunk at its end."""
    try:
        head, tail, _ = _ends(path, len(PNG_IEND))
    except OSError as e:
        return f'unreadable ({e.strerror or e})'
    if not head.startswith(PNG_SIGNATURE[:len(head)]) or len(head) < len(PNG_SIGNATURE) - 4:
        return 'not a PNG file'
    if tail != PNG_IEND:
        return 'PNG cut short (no IEND chunk at its end)'
    return None


def jpeg_problem(data: bytes) -> str | None:
    """Why the JPEG bytes ``data`` are not whole: no start-of-image marker, or no end-of-image marker
    at the end (trailing zero padding allowed). Decoders fill a cut-off JPEG with grey silently."""
    if not data.startswith(JPEG_SOI):
        return 'not a JPEG file'
    if not data.rstrip(b'\x00')[-2:] == JPEG_EOI:
        return 'JPEG cut short (no end-of-image marker)'
    return None


def intact(path: str, members: Iterable[str] = ()) -> str | None:
    """Why the file at ``path`` is not whole, by its extension (``.npz``, ``.png``, ``.jpg``/``.jpeg``);
    None when it is, or when the extension has no structural check. A missing file, a directory or a
    dangling link is not whole."""
    if not os.path.isfile(path):
        return 'a directory' if os.path.isdir(path) else 'a dangling symbolic link' if os.path.islink(path) \
            else 'missing'
    ext = os.path.splitext(path)[1].lower()
    if ext == '.npz':
        return npz_problem(path, members)
    if ext == '.png':
        return png_problem(path)
    if ext in ('.jpg', '.jpeg'):
        try:
            head, tail, _ = _ends(path, 4096)    # the end-of-image marker may follow zero padding
        except OSError as e:
            return f'unreadable ({e.strerror or e})'
        return jpeg_problem(head[:2] + tail)
    return None


def file_digest(path: str) -> dict:
    """``{'bytes', 'crc32'}`` of a file: what a status record keeps of each file it vouches for, so
    that a file damaged after the run (truncated, overwritten, bit-flipped) is not trusted."""
    crc, n = 0, 0
    with open(path, 'rb') as f:
        while True:
            chunk = f.read(1 << 20)
            if not chunk:
                break
            crc, n = zlib.crc32(chunk, crc), n + len(chunk)
    return {'bytes': n, 'crc32': crc}


__all__ = ['file_digest', 'intact', 'jpeg_problem', 'npz_problem', 'png_problem']
