"""ament_python package joint_slave (also installable with pip)."""
import importlib.util
import sys
from glob import glob
from pathlib import Path

from setuptools import Extension, find_packages, setup

package_name = 'joint_slave'

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config', glob('config/*.yaml')),
]


def _ros_prefix() -> Path:
    """The environment the ROS wheels are installed in (their include/ and lib/): the one
    rclpy is in. Not sys.prefix alone: colcon points that at its install folder."""
    spec = importlib.util.find_spec('rclpy')
    if spec is not None and spec.origin:
        prefix = Path(spec.origin).resolve().parents[4]  # lib/python3.x/site-packages/rclpy
        if (prefix / 'include' / 'rcl').is_dir():
            return prefix
    return Path(sys.prefix)


def _writerset_include() -> str:
    """Where lower_body_runtime's _writerset.h is: beside the installed package (it ships the
    header as package data), else in this source tree's sibling."""
    spec = importlib.util.find_spec('lower_body_runtime')  # located, not imported
    here = Path(spec.origin).parent if spec is not None and spec.origin else None
    if here is not None and (here / '_writerset.h').is_file():
        return str(here)
    return str(Path(__file__).resolve().parent.parent / 'lower_body_runtime'
               / 'lower_body_runtime')


# The slave's nominal servo tick in C (joint_slave/_fasttick.c, see fast_tick.py) and its
# typed loop state (_loopstate.c, the twin of loop_state.py), against
# rcl's headers and libraries from the ROS wheels (the environment's include/ and lib/), as
# lower_body_msgs_py's _rclhot. Optional: without it the slave ticks in Python.
_prefix = _ros_prefix()
_fast_tick = Extension(
    f'{package_name}._fasttick',
    sources=[f'{package_name}/_fasttick.c', f'{package_name}/_loopstate.c'],
    # lower_body_runtime's _writerset.h: the interface of the WriterSet the tick checks
    include_dirs=[_writerset_include()]
    + sorted(str(p) for p in (_prefix / 'include').glob('*') if p.is_dir()),
    library_dirs=[str(_prefix / 'lib')], runtime_library_dirs=[str(_prefix / 'lib')],
    libraries=['rcl', 'rmw', 'rcutils'],
    extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'], optional=True)

setup(
    name=package_name,
    ext_modules=[_fast_tick],
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Lower-body control team',
    maintainer_email='team@lower-body.invalid',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={'console_scripts': ['slave = joint_slave.node:main']},
)
