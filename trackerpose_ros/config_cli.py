"""``trackerpose config defaults | check FILE...``: every parameter, and config validation."""

from __future__ import annotations

import argparse
from pathlib import Path

from trackerpose_ros.config import parse_sections, read_yaml_file
from trackerpose_ros.schema import config_problems, render_defaults


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='action', required=True)
    sub.add_parser('defaults', help='print every parameter of every node with its default, unit '
                   'and description (a complete params file)')
    check = sub.add_parser('check', help='validate rig configs, scenarios or calibration files '
                           'as the rig does before it starts: unknown sections and keys, bad '
                           'values and the calibration file a config names')
    check.add_argument('files', nargs='+', type=Path, metavar='FILE',
                       help='rig config, scenario or calibration YAML file')


def check_file(path: Path) -> list[str]:
    """``['ok']`` or every problem of the config, scenario or calibration file at ``path``
    (``ValueError`` naming the file for one that cannot be read)."""
    data = read_yaml_file(path, 'config') or {}
    from trackerpose_ros.calibration.files import ROOT, load_calibration

    if isinstance(data, dict) and ROOT in data:
        load_calibration(path)
        return ['ok (calibration file)']
    sections = parse_sections(data, str(path))
    if not sections:
        raise ValueError(f'{path}: no sections: neither a rig config or scenario (node sections, '
                         f'/**) nor a calibration file ({ROOT}:)')
    return [str(problem) for problem in config_problems(sections)] or ['ok']


def run(args: argparse.Namespace) -> int:
    if args.action == 'defaults':
        print(render_defaults(), end='')
        return 0
    failed = 0
    for path in args.files:
        try:
            results = check_file(path)
        except ValueError as exc:
            results = [str(exc)]
        if results[0].startswith('ok'):
            print(f'{path}: {results[0]}')
            continue
        failed += 1
        for text in results:
            print(text if text.startswith(str(path)) else f'{path}: {text}')
    return 1 if failed else 0
