"""The project README's commands name existing tools and configs, and the tools answer --help."""
import os.path as osp
import re
import subprocess
import sys

import pytest

from tests._deps import require

require('mmdet3d')

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
README = osp.join(REPO, 'projects', 'ShelfOcc', 'README.md')


def test_readme_paths_exist():
    text = open(README).read()
    tools = set(re.findall(r'tools/[\w.]+\.(?:py|sh)', text))
    configs = set(re.findall(r'configs/[\w./-]+\.py', text))
    configs |= {osp.join('configs', 'shelfocc', c) for c in re.findall(r'`(lss-[\w.-]+\.py)`', text)}
    assert {'tools/train.py', 'tools/test.py', 'tools/dist_train.sh', 'tools/train_demo.py'} <= tools
    for path in sorted(tools | configs):
        assert osp.isfile(osp.join(REPO, path)), f'README names a missing file: {path}'


@pytest.mark.parametrize('tool', ['train.py', 'test.py', 'train_demo.py'])
def test_tool_help(tool):
    res = subprocess.run([sys.executable, osp.join(REPO, 'tools', tool), '--help'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and 'usage' in res.stdout
