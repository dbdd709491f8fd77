"""ament_python package lower_body_sim (also installable with pip)."""
from glob import glob

from setuptools import Extension, find_packages, setup

package_name = 'lower_body_sim'

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config', glob('config/*.yaml')),
]

# The sim's nominal effort-command callback in C (lower_body_sim/_effortgate.c, see
# effort_gate.py): Python's C API only. Optional: without it the sim takes every command in
# Python.
_effort_gate = Extension(f'{package_name}._effortgate',
                         sources=[f'{package_name}/_effortgate.c'],
                         extra_compile_args=['-O2', '-std=c11'], optional=True)

# The per-step small-matrix arithmetic of the rotor shaping in C (lower_body_sim/_shaping.c,
# see physics.py): Python's C API only. Optional: without it numpy does it.
_shaping = Extension(f'{package_name}._shaping', sources=[f'{package_name}/_shaping.c'],
                     depends=[f'{package_name}/_step_math.h'],
                     extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'], optional=True)

# The sim's nominal step in C (lower_body_sim/_nominalstep.c, see nominal_step.py): Python's
# C API only. Optional: without it the sim steps in Python.
_nominal_step = Extension(f'{package_name}._nominalstep',
                          sources=[f'{package_name}/_nominalstep.c'],
                          depends=[f'{package_name}/_step_math.h'],
                          extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'],
                          optional=True)

setup(
    name=package_name,
    ext_modules=[_effort_gate, _shaping, _nominal_step],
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
