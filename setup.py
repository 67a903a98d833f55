"""ShelfOcc: installs the package ``shelfocc`` from ``projects/ShelfOcc/shelfocc``.

``pip install -e .``        label generation (numpy, numba, OpenCV)
``pip install -e .[mm]``    + the mmdetection3d plugin stack (torch, mmengine, mmcv, mmdet, mmdet3d)
``pip install -e .[labelgen]`` + the foundation-model stages and orchestration (transformers, ray, nuscenes-devkit)
"""
import os

from setuptools import find_packages, setup

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join('projects', 'ShelfOcc')


def read_requirements(name):
    with open(os.path.join(HERE, 'requirements', name)) as f:
        return [ln.strip() for ln in f if ln.strip() and not ln.startswith('#')]


def read_version():
    ns = {}
    with open(os.path.join(HERE, SRC, 'shelfocc', 'version.py')) as f:
        exec(f.read(), ns)
    return ns['__version__']


setup(
    name='shelfocc',
    version=read_version(),
    description='Camera-only 3D semantic occupancy pseudo-labels and an mmdetection3d plugin',
    author='ShelfOcc developers',
    license='Apache-2.0',
    python_requires='>=3.10',   # torch 2.13.0 and the mm stack have no wheels for 3.9
    package_dir={'': SRC},
    packages=find_packages(where=SRC),
    include_package_data=True,
    package_data={'shelfocc': ['data/*.json', 'data/*.txt']},
    install_requires=read_requirements('runtime.txt'),
    extras_require={
        'mm': read_requirements('mminstall.txt'),
        'tests': read_requirements('tests.txt'),
        'labelgen': read_requirements('labelgen.txt'),
    },
    zip_safe=False,
)
