"""The layers of the stack: imports point down only, and each package.xml says what its
package imports.

    lower_body_tools, lower_body_bringup      tooling, on top: may import anything
    joint_slave, lower_body_sim, lower_body_master
                                              the nodes: never each other
    lower_body_control                        the maths: the contract and the description
    lower_body_runtime                        what spins: the contract
    lower_body_description                    the robot: the contract
    lower_body_msgs_py                        the contract: nothing of ours, no rclpy

Every import statement of every module (functions' own imports too) is read with ``ast``;
a package's unit tests (``src/<pkg>/test/``) follow its rule too.
"""
from __future__ import annotations

import ast
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'

CONTRACT = 'lower_body_msgs_py'
NODES = {'joint_slave', 'lower_body_sim', 'lower_body_master'}
TOOLING = {'lower_body_bringup', 'lower_body_tools'}
#: What each package may import of ours.
ALLOWED = {
    CONTRACT: set(),
    'lower_body_description': {CONTRACT},
    'lower_body_runtime': {CONTRACT},
    'lower_body_control': {CONTRACT, 'lower_body_description'},
    **{node: {CONTRACT, 'lower_body_description', 'lower_body_control', 'lower_body_runtime'}
       for node in NODES},
    **{tool: {CONTRACT, 'lower_body_description', 'lower_body_control', 'lower_body_runtime',
              *NODES, *TOOLING} for tool in TOOLING},
}
OURS = set(ALLOWED)
#: Packages whose modules must not import rclpy (the pure layers).
NO_RCLPY = {CONTRACT, 'lower_body_control'}


def modules(package: str) -> list[Path]:
    return sorted((SRC / package / package).rglob('*.py'))


def unit_tests(package: str) -> list[Path]:
    return sorted((SRC / package / 'test').glob('*.py'))


def imported(path: Path) -> set[str]:
    """Top-level names of every package the module imports (absolute imports)."""
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split('.')[0])
    return out


def test_every_package_is_in_the_layer_table():
    on_disk = {p.name for p in SRC.iterdir() if (p / 'package.xml').exists()}
    assert on_disk == OURS


@pytest.mark.parametrize('package', sorted(ALLOWED))
def test_imports_point_down_only(package):
    wrong = {}
    for path in modules(package):
        bad = (imported(path) & OURS) - ALLOWED[package] - {package}
        if package in NO_RCLPY and 'rclpy' in imported(path):
            bad.add('rclpy')
        if bad:
            wrong[str(path.relative_to(SRC))] = sorted(bad)
    assert not wrong, wrong


@pytest.mark.parametrize('package', sorted(ALLOWED))
def test_unit_tests_import_only_what_their_package_may(package):
    wrong = {str(p.relative_to(SRC)): sorted(bad) for p in unit_tests(package)
             if (bad := (imported(p) & OURS) - ALLOWED[package] - {package})}
    assert not wrong, wrong


@pytest.mark.parametrize('package', sorted(ALLOWED))
def test_package_xml_declares_every_package_of_ours_it_imports(package):
    used = set().union(*(imported(p) for p in modules(package))) & OURS - {package}
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    declared = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    assert root.findtext('name') == package
    assert used <= declared, sorted(used - declared)
    assert (declared & OURS) <= ALLOWED[package], sorted((declared & OURS) - ALLOWED[package])


# Compiled code is a kernel or generic runtime: it takes what it needs as arguments and
# typed objects, and reads or writes no Python object's attribute by name.
BY_NAME = ('PyObject_GetAttr', 'PyObject_SetAttr', 'PyObject_DelAttr', 'PyObject_HasAttr',
           'PyObject_CallMethod', 'PyObject_VectorcallMethod', 'PyUnicode_InternFromString',
           '_PyObject_GetAttrId', 'PyObject_GenericGetAttr')
#: Packages whose compiled code is held to it (the sim's joins once its step is typed).
TYPED_COMPILED = ('lower_body_msgs_py', 'lower_body_control', 'lower_body_runtime',
                  'joint_slave', 'lower_body_master')


@pytest.mark.parametrize('package', TYPED_COMPILED)
def test_compiled_code_reads_no_attribute_by_name(package):
    sources = sorted((SRC / package / package).glob('*.[ch]'))
    wrong = {str(p.relative_to(SRC)): found for p in sources
             if (found := [name for name in BY_NAME if name in p.read_text()])}
    assert not wrong, wrong
