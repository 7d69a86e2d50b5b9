"""Options of the recorder and the player: one validated dataclass each, fed by the ROS
parameters of ``bag_recorder`` / ``bag_player`` and by ``trackerpose bag record | play``.

A bad value raises ``ValueError`` naming the parameter and the allowed values.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import partial

from trackerpose_ros.core.params import param, validate

# Every option shapes the bag or the playback from the start: none changes while a node runs.
_option = partial(param, read_only=True)

STORAGES = ('mcap', 'sqlite3')
COMPRESSIONS = ('none', 'zstd')


def _topic_names(label: str, names: tuple[str, ...]) -> None:
    for name in names:
        if not name.strip('/'):
            raise ValueError(f'{label} must be a list of topic names, got {name!r}')


def check_regex(label: str, pattern: str) -> None:
    """``ValueError`` naming ``label`` and the error if ``pattern`` is not a regular expression."""
    try:
        re.compile(pattern)
    except re.error as err:
        raise ValueError(f'{label} = {pattern!r} is not a valid regular expression: {err}') \
            from None


def absolute(topic: str) -> str:
    """A topic name as the graph reports it (``chatter`` → ``/chatter``)."""
    return topic if topic.startswith('/') else f'/{topic}'


@dataclass(frozen=True)
class RecordOptions:
    """What ``bag_recorder`` records and how it writes the bag."""

    output: str = _option('', 'bag folder to create; empty = rosbag2_YYYY_MM_DD-HH_MM_SS here')
    all_topics: bool = _option(False, 'record every topic (hidden ones excepted)')
    topics: tuple[str, ...] = _option((), 'topics to record', element=str)
    regex: str = _option('', 'record the topics matching this regular expression')
    exclude_regex: str = _option('', 'do not record the topics matching this regular expression')
    storage: str = _option('mcap', 'storage plugin', choices=STORAGES)
    max_bag_size: int = _option(0, 'split the bag into a new file at this size; 0 = never',
                                'bytes', low=0)
    max_bag_duration: float = _option(0.0, 'split the bag into a new file after this much '
                                      'receive time; 0 = never', 's', low=0.0)
    compression: str = _option('none', 'chunk compression (MCAP only)', choices=COMPRESSIONS)

    def __post_init__(self) -> None:
        validate(self)
        _topic_names('topics', self.topics)
        object.__setattr__(self, 'topics', tuple(absolute(t) for t in self.topics))
        check_regex('regex', self.regex)
        check_regex('exclude_regex', self.exclude_regex)
        if not (self.all_topics or self.topics or self.regex):
            raise ValueError('nothing to record: give topics (TOPIC ... / --topics, node: '
                             '-p topics:=[...]), all topics (-a, node: -p all_topics:=true) '
                             'or a regex (-e REGEX, node: -p regex:=...)')
        if self.compression != 'none' and self.storage != 'mcap':
            raise ValueError(f'compression = {self.compression!r} needs storage = mcap '
                             '(chunk compression); sqlite3 bags are written uncompressed')

    def selects(self, topic: str) -> bool:
        """Whether ``topic`` is to be recorded: listed, or matched by ``all_topics``/``regex``
        and not by ``exclude_regex``; hidden topics (``/_x``, ``/a/_b``) only when listed."""
        if topic in self.topics:
            return True
        if any(part.startswith('_') for part in topic.split('/')):
            return False
        if self.exclude_regex and re.search(self.exclude_regex, topic):
            return False
        return self.all_topics or bool(self.regex and re.search(self.regex, topic))


def parse_remaps(remaps: tuple[str, ...]) -> dict[str, str]:
    """``('old:=new', …)`` as ``{'/old': '/new'}``; ``ValueError`` naming a malformed entry."""
    out = {}
    for entry in remaps:
        old, sep, new = entry.partition(':=')
        if not sep or not old.strip('/') or not new.strip('/'):
            raise ValueError(f'remap entry {entry!r} must be old_topic:=new_topic')
        out[absolute(old)] = absolute(new)
    return out


@dataclass(frozen=True)
class PlayOptions:
    """What ``bag_player`` plays and how."""

    bag: str = _option('', 'bag folder, or a lone .mcap / .db3 file')
    rate: float = _option(1.0, 'playback speed factor', low=1e-3, high=1e3)
    clock_hz: float = _option(0.0, 'publish /clock from bag time at this rate; 0 = no /clock',
                              'Hz', low=0.0, high=1e4)
    loop: bool = _option(False, 'start again at the end')
    start_offset: float = _option(0.0, 'skip this much bag time from the start', 's', low=0.0)
    topics: tuple[str, ...] = _option((), 'play only these topics; empty = all', element=str)
    exclude_topics: tuple[str, ...] = _option((), 'do not play these topics', element=str)
    remap: tuple[str, ...] = _option((), 'rename topics, entries old:=new', element=str)
    start_paused: bool = _option(False, 'wait for ~/resume (or ~/play_next) before playing')
    wait_for_subscribers_s: float = _option(
        0.0, 'before playing, wait up to this long until every played topic has a subscriber '
        '(a recorder or node started beside the player loses nothing); 0 = start at once', 's',
        low=0.0, high=3600.0)

    def __post_init__(self) -> None:
        validate(self)
        if not self.bag:
            raise ValueError('bag must name a bag folder or a .mcap / .db3 file')
        _topic_names('topics', self.topics)
        object.__setattr__(self, 'topics', tuple(absolute(t) for t in self.topics))
        parse_remaps(self.remap)
