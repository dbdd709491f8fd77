"""``lower_body_ros2 security policy`` on the real graph of a one-leg ppd stack with a
recorder: least privilege per enclave, the loop's topics allowed only where they belong.

The nodes start in the test process with discovery off (the session's ROS_DOMAIN_ID), for
as long as their graph takes to be complete: no fixed wait.
"""
from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import pytest
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import leg_joints
from lower_body_runtime.duplicates import CLAIMS_TOPIC
from lower_body_tools.cli.main import main

pytestmark = pytest.mark.dds

RIGHT = leg_joints('right')
SIM, MASTER, RECORDER = '/lower_body/sim', '/lower_body/master', '/lower_body/recorder'
SLAVES = {j: f'/lower_body/slaves/{j}' for j in RIGHT}


@pytest.fixture(scope='module')
def policy() -> ET.Element:
    out = io.StringIO()
    assert main(['security', 'policy', '--legs', 'right', '--mode', 'ppd', '--record'],
                out=out) == 0
    return ET.fromstring(out.getvalue())


def allowed(policy: ET.Element, tag: str, rule: str, name: str) -> set[str]:
    """The enclaves whose profile allows ``rule`` (publish, subscribe, reply, request) on
    ``name``."""
    return {e.get('path') for e in policy.iter('enclave')
            for group in e.iter(tag) if group.get(rule) == 'ALLOW'
            and name in {item.text for item in group}}


def test_the_policy_has_the_sros2_structure(policy):
    assert policy.tag == 'policy' and policy.get('version') == '0.2.0'
    (enclaves,) = list(policy)
    assert enclaves.tag == 'enclaves'
    for e in enclaves:
        assert e.tag == 'enclave' and e.get('path').startswith('/lower_body/')
        (profiles,) = list(e)
        (profile,) = list(profiles)
        assert profile.tag == 'profile' and profile.get('ns') == '/' and profile.get('node')
        for group in profile:
            assert group.tag in ('topics', 'services') and len(group.attrib) == 1
            assert set(group.attrib.values()) == {'ALLOW'}
            assert [item.tag for item in group] == [group.tag[:-1]] * len(group)
            assert all(item.text.startswith('/') for item in group)


def test_one_unique_enclave_per_node(policy):
    paths = [e.get('path') for e in policy.iter('enclave')]
    assert len(paths) == len(set(paths))
    assert set(paths) == {SIM, MASTER, RECORDER, *SLAVES.values()}


@pytest.mark.parametrize('joint', RIGHT)
def test_effort_commands_flow_from_their_slave_to_the_sim_only(policy, joint):
    name = topics.effort_command(joint)
    assert allowed(policy, 'topics', 'publish', name) == {SLAVES[joint]}
    assert allowed(policy, 'topics', 'subscribe', name) == {SIM, RECORDER}


@pytest.mark.parametrize('joint', RIGHT)
def test_set_points_flow_from_the_master_to_their_slave_only(policy, joint):
    name = topics.setpoint(joint)
    assert allowed(policy, 'topics', 'publish', name) == {MASTER}
    assert allowed(policy, 'topics', 'subscribe', name) == {SLAVES[joint], RECORDER}


def test_only_the_sim_publishes_joint_states(policy):
    assert allowed(policy, 'topics', 'publish', topics.JOINT_STATES) == {SIM}
    assert allowed(policy, 'topics', 'subscribe', topics.JOINT_STATES) == {*SLAVES.values(),
                                                                           RECORDER}


def test_services_as_the_nodes_have_them(policy):
    for joint, path in SLAVES.items():
        change_state = f'/{joint}_slave/change_state'  # lifecycle: served, and the master's
        assert allowed(policy, 'services', 'reply', change_state) == {path}
        assert allowed(policy, 'services', 'request', change_state) == {MASTER}
    assert allowed(policy, 'services', 'reply', topics.MASTER_ENABLE) == {MASTER}
    assert allowed(policy, 'services', 'reply', '/lower_body_sim/get_parameters') == {SIM}
    every = {SIM, MASTER, RECORDER, *SLAVES.values()}
    assert allowed(policy, 'topics', 'publish', '/rosout') == every
    assert allowed(policy, 'topics', 'publish', topics.DIAGNOSTICS) == every
    for rule in ('publish', 'subscribe'):  # every node's name claim, announced after a while
        assert allowed(policy, 'topics', rule, CLAIMS_TOPIC) == every


def test_output_file_without_a_recorder(tmp_path):
    out, path = io.StringIO(), tmp_path / 'policy.xml'
    assert main(['security', 'policy', '-o', str(path)], out=out) == 0
    assert out.getvalue().startswith(f'{path}: 7 enclaves: ')
    paths = {e.get('path') for e in ET.parse(path).getroot().iter('enclave')}
    assert paths == {SIM, MASTER, *SLAVES.values()}
