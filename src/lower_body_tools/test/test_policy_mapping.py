"""The graph -> SROS2 policy mapping on a hand-made graph, and the launcher's enclaves.

No DDS: the policy is built from :class:`NodeAccess` records written here.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from lower_body_bringup.launcher import command, enclave, parse_args
from lower_body_bringup.stack import StackSpec
from lower_body_tools.security.policy import POLICY_VERSION, NodeAccess, policy_xml

SLAVE = NodeAccess(
    enclave='/lower_body/slaves/right_knee_pitch', node='right_knee_pitch_slave',
    publish=frozenset({'/lower_body/right_knee_pitch/effort_command', '/rosout'}),
    subscribe=frozenset({'/lower_body/right_knee_pitch/setpoint', '/joint_states'}),
    reply=frozenset({'/right_knee_pitch_slave/change_state'}))
MASTER = NodeAccess(
    enclave='/lower_body/master', node='master',
    publish=frozenset({'/lower_body/right_knee_pitch/setpoint'}),
    request=frozenset({'/right_knee_pitch_slave/change_state'}))


def rules(profile: ET.Element) -> dict[tuple[str, str], list[str]]:
    """(element, rule) -> the names, e.g. ('topics', 'publish') -> [...]."""
    out = {}
    for group in profile:
        assert len(group.attrib) == 1, group.attrib  # one rule per element
        (rule, value), = group.attrib.items()
        assert value == 'ALLOW'
        out[(group.tag, rule)] = [item.text for item in group]
    return out


def test_each_node_gets_an_enclave_with_exactly_its_names():
    root = ET.fromstring(policy_xml([SLAVE, MASTER]))
    assert root.tag == 'policy' and root.get('version') == POLICY_VERSION
    enclaves = root.find('enclaves').findall('enclave')
    assert [e.get('path') for e in enclaves] == ['/lower_body/master',
                                                 '/lower_body/slaves/right_knee_pitch']
    profiles = {e.get('path'): e.find('profiles').findall('profile') for e in enclaves}
    assert all(len(p) == 1 for p in profiles.values())
    slave = profiles['/lower_body/slaves/right_knee_pitch'][0]
    assert (slave.get('ns'), slave.get('node')) == ('/', 'right_knee_pitch_slave')
    assert rules(slave) == {
        ('topics', 'publish'): ['/lower_body/right_knee_pitch/effort_command', '/rosout'],
        ('topics', 'subscribe'): ['/joint_states', '/lower_body/right_knee_pitch/setpoint'],
        ('services', 'reply'): ['/right_knee_pitch_slave/change_state']}
    assert [g.tag for g in slave] == ['topics', 'topics', 'services']  # empty: no element
    assert rules(profiles['/lower_body/master'][0]) == {
        ('topics', 'publish'): ['/lower_body/right_knee_pitch/setpoint'],
        ('services', 'request'): ['/right_knee_pitch_slave/change_state']}


def test_the_document_has_its_declaration_and_parses_again():
    text = policy_xml([MASTER])
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<policy version="0.2.0">')
    assert ET.fromstring(text).find('enclaves/enclave/profiles/profile') is not None


def test_a_shared_enclave_is_refused():
    twin = NodeAccess(enclave=MASTER.enclave, node='other')
    with pytest.raises(ValueError, match='shared'):
        policy_xml([MASTER, twin])


def test_relative_names_are_refused():
    relative = NodeAccess(enclave='/lower_body/x', node='x', publish=frozenset({'chatter'}))
    with pytest.raises(ValueError, match='not fully qualified'):
        policy_xml([relative])


def test_every_node_of_the_largest_stack_has_an_enclave_of_its_own():
    spec = StackSpec(legs='both', record='r.mcap', tf=True, foxglove=True)
    paths = [enclave(ns) for ns in spec.nodes()]
    assert len(set(paths)) == len(paths) == 15
    assert '/lower_body/slaves/left_ankle_pitch' in paths
    assert {'/lower_body/sim', '/lower_body/master', '/lower_body/recorder',
            '/lower_body/state_publisher', '/lower_body/live_view'} <= set(paths)


def test_the_launcher_passes_the_enclave_only_when_asked():
    slave = next(ns for ns in StackSpec().nodes() if ns.role == 'slave')
    assert '--enclave' not in command(slave, ['p.yaml'])
    cmd = command(slave, ['p.yaml'], enclaves=True)
    assert cmd[cmd.index('--ros-args'):][-2:] == ['--enclave',
                                                  f'/lower_body/slaves/{slave.parameters["joint"]}']


def test_the_launcher_option_is_off_by_default():
    assert parse_args(['--enclaves']).enclaves and not parse_args([]).enclaves
