"""shelfocc.runs.memory: glibc's mmap threshold for label runs."""
import platform

import pytest

from shelfocc.runs import memory


def test_users_setting_wins(monkeypatch):
    monkeypatch.setattr(memory, '_done', False)
    monkeypatch.setenv('MALLOC_MMAP_THRESHOLD_', '65536')
    assert memory.return_freed_arrays() is False and memory._done is False


@pytest.mark.skipif(platform.libc_ver()[0] != 'glibc', reason='mallopt is glibc only')
def test_threshold_is_set_once_on_glibc(monkeypatch):
    monkeypatch.setattr(memory, '_done', False)
    monkeypatch.delenv('MALLOC_MMAP_THRESHOLD_', raising=False)
    assert memory.return_freed_arrays() is True and memory._done is True
    assert memory.return_freed_arrays() is True  # idempotent
