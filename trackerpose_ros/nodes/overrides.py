"""Parameters given to a node by name that it does not declare (a typo runs silently otherwise).

rclpy ignores an override for a parameter the node never declares: ``-p lock_treshold:=0.1``
leaves ``lock_threshold`` at its default without a word. This module reads the explicit
overrides of the process's ROS arguments — ``-p NAME:=VALUE`` and ``-p NODE:NAME:=VALUE``, and
the sections of ``--params-file`` files that name the node (``NODE``, ``/NODE``, ``/NS/NODE``) —
and returns those no node it applies to has declared. Wildcard sections (``/**``, ``/**/NODE``)
are skipped: they hold what several nodes share and each takes what it declares.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from rclpy.node import Node

from trackerpose_ros.core.params import closest_names

PARAMETER_FLAGS = ('-p', '--param')
PARAMS_FILE_FLAG = '--params-file'


def ros_arguments(argv: Sequence[str]) -> list[str]:
    """The arguments inside ``--ros-args … [--]`` sections of ``argv``."""
    out: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside:
            out.append(arg)
    return out


def _flatten(values: Mapping[str, Any], prefix: str = '') -> list[str]:
    names = []
    for key, value in values.items():
        if isinstance(value, Mapping):
            names += _flatten(value, f'{prefix}{key}.')
        else:
            names.append(f'{prefix}{key}')
    return names


def _section_names(node: Node) -> set[str]:
    name, namespace = node.get_name(), node.get_namespace().rstrip('/')
    return {name, f'/{name}', f'{namespace}/{name}'}


def explicit_overrides(argv: Sequence[str], node: Node) -> tuple[list[str], list[str]]:
    """``(for_this_node, for_every_node)``: parameter names ``argv`` sets for ``node`` by its
    name, and those it sets globally (``-p NAME:=VALUE``)."""
    args = ros_arguments(argv)
    mine, every = [], []
    sections = _section_names(node)
    for flag, value in zip(args, args[1:], strict=False):
        if flag in PARAMETER_FLAGS and ':=' in value:
            target, _, _ = value.partition(':=')
            scope, colon, name = target.rpartition(':')
            if not colon:
                every.append(target)
            elif scope in sections:
                mine.append(name)
        elif flag == PARAMS_FILE_FLAG:
            content = yaml.safe_load(Path(value).read_text()) or {}
            for key, section in content.items():
                if '*' not in str(key) and str(key) in sections and isinstance(section, Mapping):
                    mine += _flatten(section.get('ros__parameters') or {})
    return mine, every


def undeclared_overrides(argv: Sequence[str], nodes: Iterable[Node]) -> list[str]:
    """One description per parameter set by name that the node(s) it targets do not declare,
    with the closest declared names as a suggestion."""
    nodes = list(nodes)
    problems = []
    global_names: set[str] = set()
    for node in nodes:
        mine, every = explicit_overrides(argv, node)
        global_names.update(every)
        for name in mine:
            if not node.has_parameter(name):
                problems.append(_describe(name, [node]))
    for name in sorted(global_names):
        if not any(node.has_parameter(name) for node in nodes):
            problems.append(_describe(name, nodes))
    return problems


def _describe(name: str, nodes: list[Node]) -> str:
    declared = sorted({p for node in nodes for p in node.list_parameters([], 0).names})
    close = closest_names(name, declared)
    who = ', '.join(node.get_name() for node in nodes)
    hint = f'; did you mean {" or ".join(close)}?' if close else ''
    return f'unknown parameter {name}: {who} declares no such parameter{hint}'
