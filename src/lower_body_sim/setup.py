"""ament_python package lower_body_sim (also installable with pip)."""
from glob import glob

from setuptools import Extension, find_packages, setup

package_name = 'lower_body_sim'

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config', glob('config/*.yaml')),
]

# The per-step small-matrix arithmetic of the rotor shaping in C (lower_body_sim/_shaping.c,
# see physics.py): Python's C API only. Optional: without it numpy does it.
_shaping = Extension(f'{package_name}._shaping', sources=[f'{package_name}/_shaping.c'],
                     depends=[f'{package_name}/_step_math.h'],
                     extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'], optional=True)

# The sim's typed loop state in C (lower_body_sim/_simloop.c and the types' files, see
# loop_state.py), and the two hot paths that work on it: the nominal effort-command callback
# (_effortgate.c, effort_gate.py) and the nominal step (_nominalstep.c, nominal_step.py).
# Python's C API only. Optional: without them the sim runs its Python path, on the Python
# twins of the state.
_STATE_H = [f'{package_name}/_simstate.h', f'{package_name}/_step_math.h']
_C_FLAGS = ['-O2', '-std=c11', '-ffp-contract=off']
_sim_loop = Extension(
    f'{package_name}._simloop', sources=[f'{package_name}/{name}.c' for name in (
        '_simloop', '_simstate', '_barrier', '_probe', '_layout', '_stepcounter',
        '_bodycache')], depends=_STATE_H, extra_compile_args=_C_FLAGS, optional=True)
_effort_gate = Extension(f'{package_name}._effortgate',
                         sources=[f'{package_name}/_effortgate.c', f'{package_name}/_simstate.c'],
                         depends=_STATE_H, extra_compile_args=_C_FLAGS, optional=True)
_nominal_step = Extension(f'{package_name}._nominalstep',
                          sources=[f'{package_name}/_nominalstep.c',
                                   f'{package_name}/_simstate.c'],
                          depends=_STATE_H, extra_compile_args=_C_FLAGS, optional=True)

setup(
    name=package_name,
    ext_modules=[_shaping, _sim_loop, _effort_gate, _nominal_step],
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Lower-body control team',
    maintainer_email='team@lower-body.invalid',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={'console_scripts': ['sim = lower_body_sim.node:main']},
)
