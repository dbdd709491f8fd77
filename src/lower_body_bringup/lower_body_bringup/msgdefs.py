"""ROS 2 message definitions as rosbag2 stores them in MCAP schemas (``ros2msg`` encoding).

The text is the message's ``.msg`` file followed by each nested type's, separated by a line
of 80 '=' and ``MSG: pkg/Type`` — the format rosbag2, Foxglove and mcap-ros2-support read.
The ``.msg`` files come with the message packages (``share/<pkg>/msg``).
"""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) / 'share' for p in prefixes + [sys.prefix]]


#: Definitions of types whose package the PyPI wheels lack, written out (their .msg file's
#: fields): the recorder writes them itself (tf2_msgs/TFMessage: the recorded /tf).
NOT_INSTALLED = {('tf2_msgs', 'TFMessage'): 'geometry_msgs/TransformStamped[] transforms\n'}


def _msg_text(pkg: str, name: str) -> str:
    """The .msg file's text, or the definition written out in :data:`NOT_INSTALLED`."""
    try:
        return _msg_file(pkg, name).read_text()
    except FileNotFoundError:
        if (pkg, name) in NOT_INSTALLED:
            return NOT_INSTALLED[pkg, name]
        raise


def _msg_file(pkg: str, name: str) -> Path:
    for share in _share_dirs():
        path = share / pkg / 'msg' / f'{name}.msg'
        if path.is_file():
            return path
    raise FileNotFoundError(f'{pkg}/msg/{name}.msg not found under {_share_dirs()}')


def _field_types(text: str, pkg: str) -> list[str]:
    found = []
    for line in text.splitlines():
        words = line.split('#', 1)[0].split()
        if len(words) < 2 or '=' in words[1] or (len(words) > 2 and words[2].startswith('=')):
            continue  # blank, comment or constant
        base = words[0].split('[', 1)[0].split('<=', 1)[0]
        if base in PRIMITIVES:
            continue
        if base == 'Header':
            found.append('std_msgs/Header')
        elif '/' in base:
            found.append(base.replace('/msg/', '/'))
        else:
            found.append(f'{pkg}/{base}')
    return found


@functools.lru_cache(maxsize=None)
def message_definition(datatype: str) -> str:
    """Full definition text of ``pkg/msg/Type`` (or ``pkg/Type``)."""
    pkg, name = datatype.split('/')[0], datatype.split('/')[-1]
    main = _msg_text(pkg, name)
    parts, seen, todo = [main], set(), _field_types(main, pkg)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split('/')
        text = _msg_text(dpkg, dname)
        parts.append('=' * 80 + f'\nMSG: {dep}\n' + text)
        todo.extend(_field_types(text, dpkg))
    return '\n'.join(parts)
