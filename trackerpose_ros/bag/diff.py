"""Compare two bags topic by topic, message by message, field by field (no ROS needed).

Messages of a topic are matched by their header stamp (types whose first field is a
``std_msgs/Header`` or a ``builtin_interfaces/Time``; a stamp repeated on a topic is matched by
its occurrence) or, for other types, by their order. A matched pair whose serialized bytes are
equal is equal; otherwise both are deserialised (with the definitions stored in the bags, else
the rosbags Jazzy type store) and compared field by field: numbers within ``tolerance``
(absolute; NaN equals NaN), everything else exactly. Receive times are not compared.

Uses: two lockstep runs of a seed must be identical (``tolerance`` 0); your node's output
against the rig's, with the largest difference per topic and the field it is in.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from trackerpose_ros.bag.msgtypes import first_field_type
from trackerpose_ros.bag.reading import Bag, BagTopic
from trackerpose_ros.cdr import NS_PER_S, header_stamp_ns
from trackerpose_ros.text_table import text_table

# Topics whose content is wall-clock or process state, never equal between two runs.
DEFAULT_EXCLUDE = r'^/(rosout|parameter_events|diagnostics)$'
STAMPED_FIRST_FIELDS = ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


class TopicsNotInBagsError(ValueError):
    """Topics asked for that neither bag has: nothing to compare them by."""


@dataclass(frozen=True)
class FieldDifference:
    """One message pair's first differing field."""

    key: int | tuple[int, int]   # header stamp [ns] and occurrence, or the message's index
    field: str
    a: Any
    b: Any


@dataclass
class TopicDiff:
    """How topic ``name`` of bag A compares with bag B."""

    name: str
    type_a: str | None
    type_b: str | None
    count_a: int = 0
    count_b: int = 0
    matched: int = 0
    differing: int = 0
    only_a: int = 0
    only_b: int = 0
    by_stamp: bool = False
    first: FieldDifference | None = None
    max_abs: float = 0.0            # largest |a − b| of a number over matched pairs
    max_abs_field: str = ''
    note: str = ''

    def identical(self, matched_only: bool = False) -> bool:
        """No differing pair (and, unless ``matched_only``, nothing in one bag only)."""
        same_type = self.type_a == self.type_b or matched_only
        return same_type and self.differing == 0 and (
            matched_only or (self.only_a == 0 and self.only_b == 0))


def _register(store: Any, topic: BagTopic) -> str:
    """Make ``topic``'s type known to ``store`` from the bag's definition; '' or why not."""
    if topic.msgtype in store.fielddefs:
        return ''
    for connection in topic.connections:
        msgdef = connection.msgdef
        text = getattr(msgdef, 'data', msgdef)
        if text:
            try:
                store.register(get_types_from_msg(text, topic.msgtype))
                return ''
            except Exception as err:  # noqa: BLE001 - any parse failure: compare bytes only
                return f'definition not readable ({err}); bytes compared'
    return 'no definition in the bag or the type store; bytes compared'


def flatten(value: Any, path: str = '') -> Iterator[tuple[str, Any]]:
    """``(field path, value)`` of every leaf of a deserialised message (``pose.position.x``,
    ``covariance[3]``)."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            if not f.name.startswith('__'):
                yield from flatten(getattr(value, f.name), f'{path}.{f.name}' if path else f.name)
    elif isinstance(value, np.ndarray):
        for i, item in enumerate(value.tolist()):
            yield f'{path}[{i}]', item
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from flatten(item, f'{path}[{i}]')
    else:
        yield path, value


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Comparer:
    """Compares the pairs of one topic, keeping its :class:`TopicDiff` up to date."""

    def __init__(self, diff: TopicDiff, store: Any, tolerance: float) -> None:
        self.diff = diff
        self.store = store if not diff.note else None
        self.tolerance = tolerance

    def compare(self, key: Any, data_a: bytes, data_b: bytes) -> None:
        d = self.diff
        d.matched += 1
        if data_a == data_b:
            return
        if self.store is None:
            self._differs(FieldDifference(key, '(serialized bytes)', len(data_a), len(data_b)))
            return
        leaves_a = dict(flatten(self.store.deserialize_cdr(data_a, d.type_a)))
        leaves_b = dict(flatten(self.store.deserialize_cdr(data_b, d.type_b)))
        first = None
        for name in [*leaves_a, *(n for n in leaves_b if n not in leaves_a)]:
            a, b = leaves_a.get(name), leaves_b.get(name)
            if _number(a) and _number(b):
                if a == b or (math.isnan(a) and math.isnan(b)):
                    continue
                gap = abs(a - b)
                if gap > d.max_abs or math.isnan(gap):
                    d.max_abs, d.max_abs_field = gap, name
                if gap <= self.tolerance:
                    continue
            elif a == b:
                continue
            if first is None:
                first = FieldDifference(key, name, a, b)
        if first is not None:
            self._differs(first)

    def _differs(self, difference: FieldDifference) -> None:
        self.diff.differing += 1
        if self.diff.first is None:
            self.diff.first = difference


def _keyed(messages: Iterator[tuple[str, int, bytes]], stamped: dict[str, bool]
           ) -> Iterator[tuple[str, Any, bytes]]:
    """``(topic, key, data)``: key = (stamp, occurrence) for stamped types, else the index."""
    seen: dict[tuple[str, int], int] = {}
    index: dict[str, int] = {}
    for topic, _, data in messages:
        if stamped[topic]:
            stamp = header_stamp_ns(data)
            n = seen.get((topic, stamp), 0)
            seen[(topic, stamp)] = n + 1
            yield topic, (stamp, n), data
        else:
            i = index.get(topic, 0)
            index[topic] = i + 1
            yield topic, i, data


def diff_bags(path_a: str, path_b: str, topics: Sequence[str] | None = None,
              exclude: str = DEFAULT_EXCLUDE, tolerance: float = 0.0) -> list[TopicDiff]:
    """Compare bag ``path_a`` with bag ``path_b``; one :class:`TopicDiff` per topic, by name.

    Parameters
    ----------
    topics : sequence of str, optional
        Compare only these (default: every topic of either bag not matching ``exclude``).
    exclude : str
        Regular expression of topic names left out (default: ``/rosout``,
        ``/parameter_events``, ``/diagnostics``; ``''``: none).
    tolerance : float
        Largest absolute difference of two numbers still counted as equal (default 0: bit
        for bit).

    Raises
    ------
    BagError
        A bag cannot be opened or read (the message names its path).
    TopicsNotInBagsError
        A topic of ``topics`` is in neither bag (the message names it and the bags' topics).
    re.error
        ``exclude`` is not a regular expression.
    """
    pattern = re.compile(exclude) if exclude else None
    # A store of its own: the bags' definitions go into it, not into the process's typestore().
    store = get_typestore(Stores.ROS2_JAZZY)
    with Bag(path_a) as bag_a, Bag(path_b) as bag_b:
        topics_a, topics_b = bag_a.topics, bag_b.topics
        # A topic in one bag only is a difference; in neither, there is nothing to compare.
        absent = sorted(set(topics or ()) - topics_a.keys() - topics_b.keys())
        if absent:
            raise TopicsNotInBagsError(
                f'{", ".join(absent)}: in neither bag; A ({path_a}) has '
                f'{", ".join(sorted(topics_a)) or "no topics"}; B ({path_b}) has '
                f'{", ".join(sorted(topics_b)) or "no topics"}')
        names = sorted(set(topics) if topics is not None else
                       {n for n in (*topics_a, *topics_b) if not (pattern and pattern.search(n))})
        diffs, comparers, stamped = {}, {}, {}
        for name in names:
            a, b = topics_a.get(name), topics_b.get(name)
            d = diffs[name] = TopicDiff(name, a.msgtype if a else None, b.msgtype if b else None)
            notes = [_register(store, t) for t in (a, b) if t is not None]
            d.note = next((n for n in notes if n), '')
            if a and b and a.msgtype != b.msgtype:
                d.note = f'types differ: {a.msgtype} vs {b.msgtype}; bytes compared'
            msgtype = (a or b).msgtype if (a or b) else ''
            d.by_stamp = stamped[name] = first_field_type(msgtype, store) in STAMPED_FIRST_FIELDS
            comparers[name] = _Comparer(d, store, tolerance)
        # Bag A's messages by topic and key until bag B's partner comes.
        unmatched: dict[str, dict[Any, bytes]] = {name: {} for name in names}
        wanted = [n for n in names if n in topics_a]
        for topic, key, data in _keyed(bag_a.messages(wanted), stamped):
            diffs[topic].count_a += 1
            unmatched[topic][key] = data
        wanted = [n for n in names if n in topics_b]
        for topic, key, data in _keyed(bag_b.messages(wanted), stamped):
            d = diffs[topic]
            d.count_b += 1
            data_a = unmatched[topic].pop(key, None)
            if data_a is None:
                d.only_b += 1
            else:
                comparers[topic].compare(key, data_a, data)
        for name, left in unmatched.items():
            diffs[name].only_a = len(left)
    return [diffs[n] for n in names]


def as_dict(diff: TopicDiff, matched_only: bool = False) -> dict[str, Any]:
    """One topic's comparison as plain JSON values (``first_difference``: stamp [ns] or message
    index, field, both values as text; ``max_abs`` ``'nan'`` when a NaN met a number)."""
    first = None
    if diff.first is not None:
        key = diff.first.key
        first = {'stamp_ns' if diff.by_stamp else 'index': key[0] if diff.by_stamp else key,
                 'field': diff.first.field, 'a': repr(diff.first.a), 'b': repr(diff.first.b)}
    return {'topic': diff.name, 'type_a': diff.type_a, 'type_b': diff.type_b,
            'count_a': diff.count_a, 'count_b': diff.count_b, 'matched': diff.matched,
            'differing': diff.differing, 'only_a': diff.only_a, 'only_b': diff.only_b,
            'max_abs': 'nan' if math.isnan(diff.max_abs) else diff.max_abs,
            'max_abs_field': diff.max_abs_field, 'first_difference': first, 'note': diff.note,
            'identical': diff.identical(matched_only)}


def _key_text(difference: FieldDifference, by_stamp: bool) -> str:
    if by_stamp:
        stamp, n = difference.key
        sec, ns = divmod(stamp, NS_PER_S)
        return f'stamp {sec}.{ns:09d} s' + (f' (occurrence {n + 1})' if n else '')
    return f'message {difference.key + 1}'


def format_diff(diffs: Sequence[TopicDiff], matched_only: bool = False) -> str:
    """A table of the comparison, then the first difference of each differing topic."""
    rows = [('topic', 'type', 'A', 'B', 'matched', 'differ', 'only A', 'only B', 'max |a-b|')]
    for d in diffs:
        rows.append((d.name, d.type_a or d.type_b or '-', str(d.count_a), str(d.count_b),
                     str(d.matched), str(d.differing), str(d.only_a), str(d.only_b),
                     f'{d.max_abs:.3g} ({d.max_abs_field})' if d.max_abs_field else '0'))
    lines = [text_table(rows)]
    differing = [d for d in diffs if not d.identical(matched_only)]
    for d in differing:
        if d.first is not None:
            f = d.first
            lines.append(f'{d.name}: first difference at {_key_text(f, d.by_stamp)}: '
                         f'{f.field} = {f.a!r} vs {f.b!r}')
        elif d.type_a is None or d.type_b is None:
            lines.append(f'{d.name}: only in bag {"A" if d.type_b is None else "B"}')
        elif d.type_a != d.type_b:
            lines.append(f'{d.name}: {d.note}')
        else:
            lines.append(f'{d.name}: {d.only_a} messages only in A, {d.only_b} only in B')
        if d.note and d.type_a == d.type_b:
            lines.append(f'{d.name}: {d.note}')
    same = len(diffs) - len(differing)
    lines.append(f'{same} of {len(diffs)} topics identical'
                 + (' (matched messages only)' if matched_only else '')
                 + (f'; differ: {", ".join(d.name for d in differing)}' if differing else ''))
    return '\n'.join(lines) + '\n'
