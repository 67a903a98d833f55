"""tests/_deps.require: a missing test dependency skips on a developer machine and fails in CI."""
import os
import subprocess
import sys

import pytest

from tests._deps import in_ci, require

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MISSING = 'shelfocc_test_no_such_module'

IN_TEST = f'''
from tests._deps import require

def test_needs_it():
    require({MISSING!r})
'''
AT_MODULE = f'''
from tests._deps import require

require({MISSING!r})

def test_needs_it():
    pass
'''


def _pytest(tmp_path, source, ci):
    path = tmp_path / 'test_probe.py'
    path.write_text(source)
    env = {k: v for k, v in os.environ.items() if k != 'CI'}
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    env['PYTEST_DISABLE_PLUGIN_AUTOLOAD'] = '1'         # a quick start; the probe needs no plugin
    if ci is not None:
        env['CI'] = ci
    return subprocess.run([sys.executable, '-m', 'pytest', str(path), '-q', '-rs', '-p', 'no:cacheprovider'],
                          cwd=str(tmp_path), env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('source', [IN_TEST, AT_MODULE], ids=['in_test', 'at_module'])
def test_missing_dependency_fails_in_ci_and_skips_elsewhere(tmp_path, source):
    r = _pytest(tmp_path, source, 'true')
    assert r.returncode != 0, r.stdout
    assert f'CI=true: {MISSING} is not installed' in r.stdout, r.stdout
    assert 'skipped' not in r.stdout.lower()
    r = _pytest(tmp_path, source, None)
    assert r.returncode in (0, 5), r.stdout + r.stderr    # 5: the skipped module left no test
    assert '1 skipped' in r.stdout and f'{MISSING} is not installed' in r.stdout, r.stdout


@pytest.mark.parametrize('value, expected', [('true', True), ('TRUE', True), ('1', True), ('yes', True),
                                             ('', False), ('false', False), ('0', False)])
def test_ci_values(monkeypatch, value, expected):
    monkeypatch.setenv('CI', value)
    assert in_ci() is expected


def test_present_module_is_returned(monkeypatch):
    for ci in ('true', ''):
        monkeypatch.setenv('CI', ci)
        assert require('json') is sys.modules['json']
