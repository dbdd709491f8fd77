"""ament_python package lower_body_runtime (also installable with pip)."""
import importlib.util
import sys
from glob import glob
from pathlib import Path

from setuptools import Extension, find_packages, setup

package_name = 'lower_body_runtime'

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


# LeanExecutor's hot wait over rcl's C API (lower_body_runtime/_rclhot.c). rcl's headers and
# libraries come with the ROS wheels, in the environment's include/<package>/ and lib/.
# Optional: where it cannot be built (no compiler, another ROS distribution) the executor
# runs its Python path (executor.hot_path() tells which).
_prefix = _ros_prefix()
_hot_path = Extension(
    f'{package_name}._rclhot', sources=[f'{package_name}/_rclhot.c'],
    include_dirs=sorted(str(p) for p in (_prefix / 'include').glob('*') if p.is_dir()),
    library_dirs=[str(_prefix / 'lib')], runtime_library_dirs=[str(_prefix / 'lib')],
    libraries=['rcl', 'rmw', 'rcutils'],
    extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'], optional=True)

# Raw readers' Python callbacks in Fast DDS's receive thread (lower_body_runtime/_rxcalls.c,
# receive_thread.py): rcl's C API as above. Optional: without it the executor takes them.
_rx_calls = Extension(
    f'{package_name}._rxcalls', sources=[f'{package_name}/_rxcalls.c'],
    include_dirs=_hot_path.include_dirs, library_dirs=_hot_path.library_dirs,
    runtime_library_dirs=_hot_path.runtime_library_dirs, libraries=['rcl', 'rmw', 'rcutils'],
    extra_compile_args=['-O2', '-std=gnu11', '-ffp-contract=off'], optional=True)

# The writers a reader takes samples from (lower_body_runtime/_writers.c, writers.py), checked
# by the compiled takes above and the slave's tick; rcl for its wake guard condition.
_writers = Extension(
    f'{package_name}._writers', sources=[f'{package_name}/_writers.c'],
    include_dirs=_hot_path.include_dirs, library_dirs=_hot_path.library_dirs,
    runtime_library_dirs=_hot_path.runtime_library_dirs, libraries=['rcl', 'rmw', 'rcutils'],
    extra_compile_args=['-O2', '-std=gnu11'], optional=True)

# The exit deadline of a node's DDS teardown (lower_body_runtime/_deadline.c, runtime.py
# arm_teardown_deadline): plain C and pthreads. Optional too (faulthandler stands in).
_deadline = Extension(
    f'{package_name}._deadline', sources=[f'{package_name}/_deadline.c'],
    extra_compile_args=['-O2', '-std=gnu11'], optional=True)

setup(
    name=package_name,
    ext_modules=[_hot_path, _rx_calls, _writers, _deadline],
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    # _writerset.h too: the WriterSet's C interface, which joint_slave's tick builds against
    package_data={package_name: ['fastdds_profiles.xml', 'fastdds_profiles_localhost.xml',
                                 'fastdds_profiles_localhost_unicast.xml', '_writerset.h']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Lower-body control team',
    maintainer_email='team@lower-body.invalid',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
