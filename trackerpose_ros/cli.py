"""The ``trackerpose`` command: ``trackerpose SUBCOMMAND ...``.

Subcommands live in their own modules, listed in :data:`COMMANDS` (one line each: name to
module path and one-line help). A module offers ``add_arguments(parser)`` and
``run(args) -> int``; it is imported only when its subcommand runs, so ``trackerpose --help``
stays fast. ``node`` is built in: it runs one node in the foreground. :func:`bounded` is the
argparse type of the subcommands' numeric options (seeds, ``--jobs``, counts).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import math
import os
import sys
from collections.abc import Callable, Sequence

from trackerpose_ros.graph import NODE_NAMES, node_spec

COMMANDS: dict[str, tuple[str, str]] = {
    'rig': ('trackerpose_ros.orchestrator', 'start the rig: each node of a config as a process'),
    'bag': ('trackerpose_ros.bag.cli', 'record, play, summarise and repair rosbag2 bags'),
    'experiment': ('trackerpose_ros.experiments.cli', "run the paper's experiments"),
    'calibrate': ('trackerpose_ros.calibration.cli', 'calibration procedures (robot, coordinates, '
                  'sphere, illumination, vibration, ...)'),
    'config': ('trackerpose_ros.config_cli', 'print every parameter; validate config files'),
    'bench': ('trackerpose_ros.bench.cli', 'measure the rig and the middleware side by side'),
    'report': ('trackerpose_ros.report.cli', 'plot a recorded rig run'),
}


def bounded(kind: type[int] | type[float], low: float,
            high: float | None = None) -> Callable[[str], int | float]:
    """An argparse ``type``: ``kind(text)``, finite and within ``[low, high]``; otherwise a usage
    error (exit status 2) such as ``argument --seed: must be >= 0, got '-3'``."""
    allowed = f'>= {low:g}' if high is None else f'in [{low:g}, {high:g}]'

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f'expected {"an integer" if kind is int else "a number"}, got {text!r}') from None
        if not (math.isfinite(value) and low <= value and (high is None or value <= high)):
            raise argparse.ArgumentTypeError(f'must be {allowed}, got {text!r}')
        return value
    return parse


def _selected(parser: argparse.ArgumentParser,
              args: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost (sub)command parser that ``args`` went through (``trackerpose bag info``)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(args, action.dest, None))
            return parser if chosen is None else _selected(chosen, args)
    return parser


def _version() -> str:
    """The installed package's version (a source tree on ``PYTHONPATH`` has none)."""
    try:
        return importlib.metadata.version('trackerpose_ros')
    except importlib.metadata.PackageNotFoundError:
        return 'unknown (not installed)'


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = argparse.ArgumentParser(
        prog='trackerpose', description='Laser-tracker robot-pose rig emulator (ROS 2).')
    parser.add_argument('--version', action='version', version=f'trackerpose_ros {_version()}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    parsers = {name: sub.add_parser(name, help=text, description=text)
               for name, (_, text) in COMMANDS.items()}
    node = sub.add_parser('node', help='run one node in the foreground',
                          description='Run one node of the rig in the foreground; arguments after '
                                      'NAME (e.g. --ros-args -p name:=value) go to the node.')
    node.add_argument('name', metavar='NAME', choices=NODE_NAMES,
                      help=f'one of: {", ".join(NODE_NAMES)}')
    node.add_argument('node_args', nargs=argparse.REMAINDER, help='passed to the node')
    return parser, parsers


def run_node(name: str, node_args: Sequence[str]) -> int:
    """Run node ``name`` in this process, as its console script would (``-h``: its usage and
    parameters instead)."""
    if node_args[:1] in (['-h'], ['--help']):
        from trackerpose_ros.schema import render_node

        print(f'usage: trackerpose node {name} [--ros-args [-p NAME:=VALUE]... '
              f'[--params-file FILE] [-r __node:=NEW_NAME]]\n\n{name}: '
              f'{node_spec(name).summary}\n\nparameters (default, description, unit; the '
              f'shared /** ones too: trackerpose config defaults):\n{render_node(name)}', end='')
        return 0
    module = f'trackerpose_ros.nodes.{name}'
    try:
        main = importlib.import_module(module).main
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        print(f'trackerpose node: {name} ({node_spec(name).summary}) is not installed: '
              f'no module {module}', file=sys.stderr)
        return 2
    sys.argv = [name, *node_args]
    code = main(args=sys.argv)
    return code if isinstance(code, int) else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``trackerpose`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, parsers = _parser()
    chosen = next((a for a in argv if not a.startswith('-')), None)
    if chosen in COMMANDS:
        module = importlib.import_module(COMMANDS[chosen][0])
        module.add_arguments(parsers[chosen])
    args, extras = parser.parse_known_args(argv)
    if extras:
        # Unknown options are reported with the usage of the subcommand they were given to; the
        # top level only knows -h, so anything before the command is its own.
        culprit = parser if argv[0].startswith('-') else _selected(parser, args)
        culprit.error(f'unrecognized arguments: {" ".join(extras)}')
    try:
        if args.command == 'node':
            return run_node(args.name, args.node_args)
        return module.run(args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (``| head``): no traceback, and none at the final flush either.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # as a process killed by SIGPIPE


if __name__ == '__main__':
    sys.exit(main())
