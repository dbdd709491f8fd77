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

# The sim's typed loop state and its nominal effort gate and step in C (lower_body_sim/
# _simloop.c and the files it names, see effort_gate.py and nominal_step.py): Python's C API
# only. Optional: without it the sim runs its Python path, on the Python twins of the state.
_SIM_LOOP = ['_simloop', '_simstate', '_barrier', '_probe', '_layout', '_stepcounter',
             '_bodycache', '_effortgate', '_nominalstep']
_sim_loop = Extension(f'{package_name}._simloop',
                      sources=[f'{package_name}/{name}.c' for name in _SIM_LOOP],
                      depends=[f'{package_name}/_simstate.h', f'{package_name}/_step_math.h'],
                      extra_compile_args=['-O2', '-std=c11', '-ffp-contract=off'],
                      optional=True)

setup(
    name=package_name,
    ext_modules=[_shaping, _sim_loop],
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
