"""Installs ``projects.bevscope``; its dependencies are read from the one
place the stack is pinned, requirements/constraints.txt.

Install mmcv first (README, "Install"): it needs its compiled ops, built
against the installed torch, which pip's build isolation would not see.
"""
import os.path as osp
from setuptools import find_packages, setup

HERE = osp.dirname(osp.abspath(__file__))
# Build and lint tools are pinned there too, but are not runtime needs.
NOT_RUNTIME = {
    'setuptools', 'ninja', 'wheel', 'pytest', 'flake8', 'isort', 'yapf'
}


def read_requirements(path='requirements/constraints.txt'):
    """Return the runtime pins of the constraints file."""
    reqs = []
    with open(osp.join(HERE, path)) as f:
        for line in f:
            line = line.split('#', 1)[0].strip()
            if line and line.split('==')[0] not in NOT_RUNTIME:
                reqs.append(line)
    return reqs


setup(
    name='bevscope',
    version='0.1.0',
    description='Self-supervised surround-view depth estimation with '
    "Bird's-Eye-View features, an MMDetection3D 1.x plugin",
    long_description=open(osp.join(HERE, 'README.md')).read(),
    long_description_content_type='text/markdown',
    license='Apache-2.0',
    packages=find_packages(include=['projects', 'projects.*']),
    # the CPU kernel's source, compiled on first use (projects.bevscope.ops)
    package_data={'projects.bevscope.ops': ['*.cpp']},
    python_requires='>=3.8',
    install_requires=read_requirements(),
    extras_require={'tests': ['pytest', 'flake8', 'isort', 'yapf']},
)
