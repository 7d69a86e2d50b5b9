"""``trackerpose bag {record,play,info,reindex,diff}``: the command line of the bag tools.

``record`` and ``play`` run the ``bag_recorder`` / ``bag_player`` nodes in this process with the
options as their parameters; ``info``, ``reindex`` and ``diff`` need no ROS. Expected failures
print one line naming the path (``error: …``) and exit with status 1 (2 for a bad option);
``diff`` exits like diff(1): 0 identical, 1 different, 2 a bag cannot be read or an option is
wrong (a topic in neither bag, a bad regex).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from functools import partial
from pathlib import Path

from rclpy.parameter import Parameter

from trackerpose_ros.bag.diff import (
    DEFAULT_EXCLUDE,
    TopicsNotInBagsError,
    as_dict,
    diff_bags,
    format_diff,
)
from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.info import format_info
from trackerpose_ros.bag.options import (
    COMPRESSIONS,
    STORAGES,
    PlayOptions,
    RecordOptions,
    check_regex,
)
from trackerpose_ros.bag.reading import Bag
from trackerpose_ros.bag.reindex import reindex
from trackerpose_ros.bag.runner import EXIT_BAG_ERROR, run_bag_node
from trackerpose_ros.nodes.bag_player import BagPlayerNode
from trackerpose_ros.nodes.bag_recorder import BagRecorderNode
from trackerpose_ros.nodes.runner import EXIT_BAD_PARAMETER

# ``--clock`` without a value: rosbag2's default /clock rate.
DEFAULT_CLOCK_HZ = 40.0
# How long --wait-for-subscribers waits by default [s of wall time].
DEFAULT_SUBSCRIBER_WAIT_S = 30.0


def _add_record(sub) -> None:
    p = sub.add_parser('record', help='record topics into a bag (like ros2 bag record)')
    p.add_argument('positional_topics', nargs='*', metavar='TOPIC', help='topics to record')
    p.add_argument('--topics', nargs='+', default=[], metavar='TOPIC', help='topics to record')
    p.add_argument('-a', '--all', dest='all_topics', action='store_true',
                   help='record every topic (hidden topics excepted)')
    p.add_argument('-e', '--regex', default='', help='record topics matching this regex')
    p.add_argument('-x', '--exclude', dest='exclude_regex', default='',
                   help='do not record topics matching this regex')
    p.add_argument('-o', '--output', default='',
                   help='bag folder to create (default rosbag2_YYYY_MM_DD-HH_MM_SS)')
    p.add_argument('-s', '--storage', choices=STORAGES, default='mcap', help='storage plugin')
    p.add_argument('-b', '--max-bag-size', type=int, default=0, metavar='BYTES',
                   help='split into a new file at this size (0 = never)')
    p.add_argument('-d', '--max-bag-duration', type=float, default=0.0, metavar='S',
                   help='split into a new file after this many seconds (0 = never)')
    p.add_argument('--compression', choices=COMPRESSIONS, default='none',
                   help='zstd chunk compression (mcap)')


def _add_play(sub) -> None:
    p = sub.add_parser('play', help='play a bag (like ros2 bag play)')
    p.add_argument('bag', help='bag folder, or a lone .mcap / .db3 file')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='playback speed factor')
    p.add_argument('--clock', dest='clock_hz', type=float, nargs='?', const=DEFAULT_CLOCK_HZ,
                   default=0.0, metavar='HZ',
                   help=f'publish /clock from bag time (default {DEFAULT_CLOCK_HZ:g} Hz)')
    p.add_argument('-l', '--loop', action='store_true', help='start again at the end')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                   help='skip this many seconds from the start')
    p.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                   help='play only these topics')
    p.add_argument('--exclude-topics', nargs='+', default=[], metavar='TOPIC',
                   help='play every topic but these (as rosbag2\'s play --exclude-topics)')
    p.add_argument('--remap', '-m', nargs='+', default=[], metavar='OLD:=NEW',
                   help='publish topic OLD as NEW')
    p.add_argument('-p', '--start-paused', action='store_true',
                   help='wait for the ~/resume or ~/play_next service')
    p.add_argument('--wait-for-subscribers', dest='wait_for_subscribers_s', type=float,
                   nargs='?', const=DEFAULT_SUBSCRIBER_WAIT_S, default=0.0, metavar='S',
                   help='before playing, wait until every played topic has a subscriber (at '
                        f'most S seconds, default {DEFAULT_SUBSCRIBER_WAIT_S:g})')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``record``, ``play``, ``info`` and ``reindex`` subcommands to ``parser``."""
    sub = parser.add_subparsers(dest='bag_command', required=True, metavar='COMMAND')
    _add_record(sub)
    _add_play(sub)
    info = sub.add_parser('info', help='summarise a bag (like ros2 bag info)')
    info.add_argument('bag', help='bag folder, or a lone .mcap / .db3 file')
    fix = sub.add_parser('reindex', help='rebuild metadata.yaml after an interrupted recording')
    fix.add_argument('bag', help='bag folder')
    _add_diff(sub)


def _add_diff(sub) -> None:
    p = sub.add_parser('diff', help='compare two bags message by message (exit 0 identical, '
                       '1 different, 2 unreadable or bad option)',
                       description='Match the messages of each topic by header stamp (else by '
                       'order) and compare them field by field; receive times are ignored.')
    p.add_argument('bag_a', metavar='A', help='bag folder, or a lone .mcap / .db3 file')
    p.add_argument('bag_b', metavar='B', help='bag folder, or a lone .mcap / .db3 file')
    p.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                   help='compare only these topics')
    p.add_argument('-x', '--exclude', default=DEFAULT_EXCLUDE, metavar='REGEX',
                   help=f'leave out topics matching this regex (default {DEFAULT_EXCLUDE!r}: '
                   "their content is wall-clock; '' for none)")
    p.add_argument('--tolerance', type=float, default=0.0, metavar='ABS',
                   help='largest absolute difference of two numbers still equal (default 0: '
                   'bit for bit)')
    p.add_argument('--matched-only', action='store_true',
                   help='messages in one bag only are not a difference')
    p.add_argument('--json', type=Path, metavar='FILE',
                   help='also write the comparison per topic to FILE')


def _parameters(options) -> list[Parameter]:
    params = []
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if isinstance(value, tuple):
            if value:
                params.append(Parameter(f.name, Parameter.Type.STRING_ARRAY, list(value)))
        else:
            params.append(Parameter(f.name, value=value))
    return params


def _record_options(args: argparse.Namespace) -> RecordOptions:
    return RecordOptions(
        output=args.output, all_topics=args.all_topics,
        topics=tuple(args.positional_topics + args.topics), regex=args.regex,
        exclude_regex=args.exclude_regex, storage=args.storage, max_bag_size=args.max_bag_size,
        max_bag_duration=args.max_bag_duration, compression=args.compression)


def _play_options(args: argparse.Namespace) -> PlayOptions:
    return PlayOptions(
        bag=args.bag, rate=args.rate, clock_hz=args.clock_hz, loop=args.loop,
        start_offset=args.start_offset, topics=tuple(args.topics),
        exclude_topics=tuple(args.exclude_topics), remap=tuple(args.remap),
        start_paused=args.start_paused, wait_for_subscribers_s=args.wait_for_subscribers_s)


_NODES = {'record': (_record_options, BagRecorderNode, 'bag_recorder'),
          'play': (_play_options, BagPlayerNode, 'bag_player')}


def _run_node(args: argparse.Namespace) -> int:
    make_options, node_class, name = _NODES[args.bag_command]
    try:
        options = make_options(args)
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    factory = partial(node_class, parameter_overrides=_parameters(options))
    return run_bag_node(factory, name, [])


def _reindex(path: str) -> int:
    metadata_path, repairs = reindex(path)
    for repair in repairs:
        print(f'finished {repair.path}: kept {repair.messages} messages '
              f'(the unfinished original is {repair.backup.name})')
    with Bag(metadata_path.parent) as bag:
        print(f'wrote {metadata_path}: {bag.message_count} messages on {len(bag.topics)} '
              f'topics in {len(bag.files)} files')
    return 0


EXIT_DIFFERENT, EXIT_UNREADABLE = 1, 2


def _diff_option_error(args: argparse.Namespace) -> str:
    """What is wrong with the options of ``bag diff`` ('' if nothing)."""
    if not args.tolerance >= 0.0:
        return f'--tolerance must be >= 0, got {args.tolerance}'
    try:
        check_regex('-x/--exclude', args.exclude)
    except ValueError as err:
        return str(err)
    return ''


def _diff(args: argparse.Namespace) -> int:
    if option_error := _diff_option_error(args):
        print(f'error: {option_error}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    try:
        diffs = diff_bags(args.bag_a, args.bag_b, args.topics, args.exclude, args.tolerance)
    except TopicsNotInBagsError as err:
        print(f'error: --topics {err}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_UNREADABLE
    print(format_diff(diffs, args.matched_only), end='')
    identical = all(d.identical(args.matched_only) for d in diffs)
    if args.json is not None:
        args.json.write_text(json.dumps({
            'a': args.bag_a, 'b': args.bag_b, 'tolerance': args.tolerance,
            'matched_only': args.matched_only, 'identical': identical,
            'topics': [as_dict(d, args.matched_only) for d in diffs]}, indent=1) + '\n')
    return 0 if identical else EXIT_DIFFERENT


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``bag`` subcommand; returns the exit status."""
    if args.bag_command in _NODES:
        return _run_node(args)
    if args.bag_command == 'diff':
        return _diff(args)
    try:
        if args.bag_command == 'info':
            with Bag(args.bag) as bag:
                print(format_info(bag), end='')
            return 0
        return _reindex(args.bag)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_BAG_ERROR
