"""The root README's commands name files that exist, and its label-generation tools answer --help."""
import os
import re
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TEXT = open(os.path.join(REPO, 'README.md')).read()
PATHS = sorted(set(re.findall(r'(?:tools|benchmarks|configs)/[\w./-]+\.(?:py|sh)', TEXT)))
LIGHT_TOOLS = ['create_shelfocc_labels.py', 'eval_labels.py', 'visualize_labels.py', 'demo.py', 'make_synthetic.py']


def test_readme_names_existing_files():
    assert 'make demo' in TEXT and 'make test' in TEXT
    assert len(PATHS) >= 8
    missing = [p for p in PATHS if not os.path.isfile(os.path.join(REPO, p))]
    assert not missing, f'README names missing files: {missing}'


@pytest.mark.parametrize('tool', LIGHT_TOOLS)
def test_tool_help(tool):
    assert f'tools/{tool}' in TEXT or tool == 'make_synthetic.py'
    res = subprocess.run([sys.executable, os.path.join(REPO, 'tools', tool), '--help'], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0 and 'usage' in res.stdout, res.stderr
