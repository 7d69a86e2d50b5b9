"""``trackerpose config defaults | check FILE...``: every parameter, and config validation."""

from __future__ import annotations

import argparse
from pathlib import Path

from trackerpose_ros.config import read_yaml_file
from trackerpose_ros.schema import check_config, render_defaults


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='action', required=True)
    sub.add_parser('defaults', help='print every parameter of every node with its default, unit '
                   'and description (a complete params file)')
    check = sub.add_parser('check', help='validate rig configs or scenarios: unknown keys and '
                           'bad values are named')
    check.add_argument('files', nargs='+', type=Path)


def run(args: argparse.Namespace) -> int:
    if args.action == 'defaults':
        print(render_defaults(), end='')
        return 0
    failed = 0
    for path in args.files:
        try:
            config = read_yaml_file(path, 'config') or {}
        except ValueError as exc:  # names the file (and the line of a YAML error) itself
            print(exc)
            failed += 1
            continue
        try:
            check_config(config)
        except ValueError as exc:
            print(f'{path}: {exc}')
            failed += 1
        else:
            print(f'{path}: ok')
    return 1 if failed else 0
