"""Running a plain-Python config file with every way it can fail named as one :class:`InputError`.

A config file is Python and runs when it is read (as mmengine's do): use only files you trust.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from shelfocc.fileio.files import InputError


def run_config_file(path: str, read: Callable[[str], Any], what: str = 'config file') -> Any:
    """``read(path)`` with its failures turned into ``InputError('<path>: ...')``: a directory or a
    dangling link in the file's place, missing, unreadable, not UTF-8, a syntax error (with its line),
    an exception of the file's own code. ``what`` names the file in the messages."""
    if os.path.lexists(path) and not os.path.isfile(path):
        raise InputError(f'{path}: {"a directory" if os.path.isdir(path) else "a dangling symbolic link"} '
                         f'where the {what} should be')
    try:
        return read(path)
    except FileNotFoundError:
        raise InputError(f'{path}: {what} not found') from None
    except OSError as e:
        raise InputError(f'{path}: cannot read the {what} ({e.strerror or e})') from None
    except SyntaxError as e:
        raise InputError(f'{path}:{e.lineno}: not a valid Python config ({e.msg})') from None
    except UnicodeDecodeError as e:
        raise InputError(f'{path}: not a text config file (not UTF-8 at byte {e.start})') from None
    except Exception as e:  # noqa: BLE001 - the file's own code failed: name the file and the error
        raise InputError(f'{path}: the {what} failed when run ({type(e).__name__}: {e})') from None
