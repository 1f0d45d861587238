"""Message definitions and type hashes as rosbag2 stores them in MCAP (no rclpy).

``schema_text('trajectory_msgs/msg/JointTrajectory')`` gives the ``ros2msg`` schema:
the top-level ``.msg`` text, then every dependency once, depth first, each after a
line of 80 ``=`` and ``MSG: pkg/Type``. ``type_hash(...)`` reads the RIHS01 hash
from the ``.json`` type description that rosidl installs next to the ``.msg``.

Interface files are looked up under ``share/<pkg>/msg`` of every prefix on
``AMENT_PREFIX_PATH`` and of ``sys.prefix`` (the PyPI wheels install there, and a
sourced colcon workspace puts only itself on ``AMENT_PREFIX_PATH``).
"""
from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

from ..errors import StableInvError

PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
SEPARATOR = '=' * 80


class InterfaceNotFoundError(StableInvError):
    """A message definition is not installed in any known prefix."""


def _prefixes():
    seen = []
    for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) + [sys.prefix]:
        if p and p not in seen:
            seen.append(p)
    return seen


def split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise InterfaceNotFoundError(f'not a message type name: {type_name!r}')


@functools.lru_cache(maxsize=None)
def _find(pkg: str, name: str, ext: str) -> Path:
    for prefix in _prefixes():
        path = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.{ext}'
        if path.is_file():
            return path
    raise InterfaceNotFoundError(
        f'{pkg}/msg/{name}.{ext} not found under share/ of {", ".join(_prefixes())}')


def msg_text(type_name: str) -> str:
    pkg, name = split_type(type_name)
    return _find(pkg, name, 'msg').read_text()


_FIELD = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+[A-Za-z0-9_]+')


def dependencies(type_name: str) -> list[str]:
    """Direct non-primitive field types of a message, as 'pkg/Type', in order."""
    pkg, _ = split_type(type_name)
    out = []
    for line in msg_text(type_name).splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD.match(line)
        if not m or re.match(r'^\s*\S+\s+[A-Za-z0-9_]+\s*=', line):
            continue  # blank, comment or constant
        base = m.group(1)
        if base in PRIMITIVES:
            continue
        if '/' not in base:
            base = 'std_msgs/Header' if base == 'Header' else f'{pkg}/{base}'
        if base not in out:
            out.append(base)
    return out


@functools.lru_cache(maxsize=None)
def schema_text(type_name: str) -> str:
    """The ``ros2msg`` schema rosbag2 writes for ``type_name``."""
    parts = [msg_text(type_name).rstrip('\n')]
    done = set()

    def visit(t):
        for dep in dependencies(t):
            if dep in done:
                continue
            done.add(dep)
            parts.append(f'{SEPARATOR}\nMSG: {dep}\n{msg_text(dep).rstrip(chr(10))}')
            visit(dep)

    visit(type_name)
    return '\n'.join(parts) + '\n'


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """RIHS01 hash of ``type_name`` from its installed type description."""
    pkg, name = split_type(type_name)
    full = f'{pkg}/msg/{name}'
    data = json.loads(_find(pkg, name, 'json').read_text())
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry['hash_string']
    raise InterfaceNotFoundError(f'no type hash for {full} in its .json description')
