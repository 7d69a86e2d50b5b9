"""Run several rig nodes in one process on one executor (``trackerpose rig --compose``).

``python -m trackerpose_ros.nodes.compose NAME [NAME ...] [--ros-args ...]``: each NAME is an
executable of the rig; every node keeps its own name, parameters and topics, and stays runnable
alone with ``ros2 run``.
"""

from __future__ import annotations

import importlib
import sys

from trackerpose_ros.graph import NODE_NAMES
from trackerpose_ros.nodes.runner import run_nodes


def factories(names: list[str]) -> list:
    """The node factories of the named executables; ``ValueError`` naming one that is not."""
    for name in names:
        if name not in NODE_NAMES:
            raise ValueError(f'{name} is not a node of the rig (nodes: {", ".join(NODE_NAMES)})')
    return [(name, importlib.import_module(f'trackerpose_ros.nodes.{name}').main.factory)
            for name in names]


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    if not names:
        sys.exit('usage: python -m trackerpose_ros.nodes.compose NAME [NAME ...] [--ros-args ...]')
    try:
        chosen = factories(names)
    except ValueError as exc:
        print(f'compose: {exc}', file=sys.stderr)
        sys.exit(2)
    sys.exit(run_nodes(chosen, [sys.argv[0], *ros_args]))


if __name__ == '__main__':
    main()
