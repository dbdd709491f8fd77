"""The graph -> SROS2 policy mapping (pure: no rclpy, no DDS).

One enclave per node, each allowed exactly what its node was seen to use: the topics it
publishes and subscribes, the services it serves (``reply``) and calls (``request``). The
XML is the sros2 policy format 0.2.0 (``ros2 security create_permission`` reads it):

    <policy version="0.2.0">
      <enclaves>
        <enclave path="/lower_body/master">
          <profiles>
            <profile ns="/" node="master">
              <topics publish="ALLOW"><topic>/lower_body/right_knee_pitch/setpoint</topic>...
              <topics subscribe="ALLOW">...</topics>
              <services reply="ALLOW">...</services>
              <services request="ALLOW">...</services>

Names are written fully qualified (leading ``/``): sros2 then uses them as they are, not
relative to the profile's namespace. Each rule has an element of its own with one rule
attribute, as sros2's ``generate_policy`` writes them (its policy classes read one per
element); an element needs at least one name, so an empty list gets none (what is not
allowed is denied).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass
from typing import Iterable

#: The sros2 policy format version written.
POLICY_VERSION = '0.2.0'


@dataclass(frozen=True)
class NodeAccess:
    """What one node uses, and the enclave it runs in. Every name fully qualified."""

    enclave: str
    node: str
    namespace: str = '/'
    publish: frozenset[str] = frozenset()
    subscribe: frozenset[str] = frozenset()
    reply: frozenset[str] = frozenset()  # services it serves
    request: frozenset[str] = frozenset()  # services it calls


#: (element, element per name, rule attribute, NodeAccess field), in the order written.
_RULES = (('topics', 'topic', 'publish', 'publish'),
          ('topics', 'topic', 'subscribe', 'subscribe'),
          ('services', 'service', 'reply', 'reply'),
          ('services', 'service', 'request', 'request'))


def check_access(nodes: Iterable[NodeAccess]) -> None:
    """Raise ``ValueError`` unless every enclave path is unique and every name fully
    qualified."""
    nodes = list(nodes)
    shared = sorted(path for path, n in Counter(a.enclave for a in nodes).items() if n > 1)
    if shared:
        raise ValueError(f'enclaves shared by more than one node: {shared}')
    for a in nodes:
        if not a.enclave.startswith('/'):
            raise ValueError(f'enclave path {a.enclave!r} of {a.node} is not absolute')
        relative = sorted(name for rule in _RULES for name in getattr(a, rule[3])
                          if not name.startswith('/'))
        if relative:
            raise ValueError(f'names of {a.node} not fully qualified: {relative}')


def policy_element(nodes: Iterable[NodeAccess]) -> ET.Element:
    """The ``<policy>`` element: the enclaves sorted by path, the names sorted."""
    nodes = sorted(nodes, key=lambda a: a.enclave)
    check_access(nodes)
    policy = ET.Element('policy', version=POLICY_VERSION)
    enclaves = ET.SubElement(policy, 'enclaves')
    for a in nodes:
        enclave = ET.SubElement(enclaves, 'enclave', path=a.enclave)
        profiles = ET.SubElement(enclave, 'profiles')
        profile = ET.SubElement(profiles, 'profile', ns=a.namespace, node=a.node)
        for tag, item, rule, attr in _RULES:
            names = sorted(getattr(a, attr))
            if not names:
                continue
            group = ET.SubElement(profile, tag, {rule: 'ALLOW'})
            for name in names:
                ET.SubElement(group, item).text = name
    return policy


def policy_xml(nodes: Iterable[NodeAccess]) -> str:
    """The policy document, indented, with its XML declaration."""
    root = policy_element(nodes)
    ET.indent(root, space='  ')
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding='unicode') \
        + '\n'
