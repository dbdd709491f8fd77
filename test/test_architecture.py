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
import re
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


#: Compiled code holds no node logic: every extension is a kernel with a flat interface or
#: works on typed state it was handed (callables, buffers, compiled state types), and none
#: reads, writes or calls a Python object's attribute by name.
_BY_NAME = re.compile(r'\b_?PyObject_(?:GetAttr|SetAttr|DelAttr|HasAttr|GetOptionalAttr|'
                      r'LookupAttr|CallMethod|VectorcallMethod|GenericGetAttr)\w*'
                      r'|\bPyUnicode_InternFromString\b')
_C_COMMENT = re.compile(r'/\*.*?\*/|//[^\n]*', re.S)


def c_sources(package: str) -> list[Path]:
    return sorted(p for p in (SRC / package / package).rglob('*') if p.suffix in ('.c', '.h'))


@pytest.mark.parametrize('package', sorted(ALLOWED))
def test_compiled_code_reads_no_attribute_by_name(package):
    found = [f'{p.relative_to(SRC)}: {m.group(0)}' for p in c_sources(package)
             for m in _BY_NAME.finditer(_C_COMMENT.sub('', p.read_text()))]
    assert not found, ('C code reads or calls Python attributes by name; hand it the '
                       'callable, buffer or typed state instead:\n' + '\n'.join(found))


def test_the_attribute_scan_sees_every_package_with_c():
    assert {p for p in ALLOWED if c_sources(p)} == {
        'lower_body_runtime', 'joint_slave', 'lower_body_sim'}


def test_the_attribute_scan_finds_what_it_forbids():
    code = ('x = PyObject_GetAttr(o, n); PyObject_SetAttrString(o, "a", v);\n'
            'r = PyObject_CallMethodOneArg(o, n, a); /* PyObject_GetAttr in a comment */\n'
            's = PyUnicode_InternFromString("_x");')
    assert [m.group(0) for m in _BY_NAME.finditer(_C_COMMENT.sub('', code))] == [
        'PyObject_GetAttr', 'PyObject_SetAttrString', 'PyObject_CallMethodOneArg',
        'PyUnicode_InternFromString']
