"""Problems a run report must not stay silent about: messages in other frames than the rig's
contract, and nodes whose last ``/diagnostics`` status is WARN/ERROR or counts trouble.

Expected frames are those the rig's own nodes publish: ``robot_motion`` (truth) and
``ekf_fusion`` (fused) stamp ``nav_msgs/Odometry`` in ``tracker`` with ``child_frame_id: smr``
(``nodes/convert.odometry``), ``environment_compensator`` its point in ``tracker``.
"""

from __future__ import annotations

import contextlib
import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from trackerpose_ros.graph import SMR_FRAME, TRACKER_FRAME

# topic: (header.frame_id, child_frame_id or None for types without one)
EXPECTED_FRAMES: dict[str, tuple[str, str | None]] = {
    '/rig/truth/odom': (TRACKER_FRAME, SMR_FRAME),
    '/tracker/point': (TRACKER_FRAME, None),
    '/fusion/odom': (TRACKER_FRAME, SMR_FRAME),
}
DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
# diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAME = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
# Counters that count trouble when > 0: rejected inputs, timeouts, missed / late / missing /
# future / out-of-order / duplicate items. Matched on whole ``_``-separated words, so e.g.
# ``command_latency_triggers`` (a setting) is not "late".
TROUBLE_COUNTER = re.compile(
    r'(^|_)(rejected|timeouts?|missed|late|missing|future|duplicates?|out_of_order)(_|$)')


def is_trouble_counter(key: str) -> bool:
    return TROUBLE_COUNTER.search(key) is not None


# A chi-square gate that accepts with probability p rejects a consistent filter's innovations
# with probability 1 - p: ``ekf_fusion`` reports ``SENSOR.gate_rejected`` with ``SENSOR.fused``
# and ``gate_probability``, and rejections are trouble only beyond this quantile of the
# Poisson count a consistent filter gives (without ``gate_probability``: any).
GATE_QUANTILE = 0.999
GATE_REJECTED = '.gate_rejected'


def expected_gate_rejections_bound(updates: int, gate_probability: float) -> int:
    """The :data:`GATE_QUANTILE` quantile of the rejections a consistent filter's gate makes in
    ``updates`` updates (Poisson, mean ``updates · (1 − p)``)."""
    from scipy.stats import poisson

    return int(poisson.ppf(GATE_QUANTILE, updates * (1.0 - gate_probability)))


@dataclass
class FrameCheck:
    """Messages of one topic in another frame than the contract's."""

    topic: str
    expected_frame: str
    expected_child: str | None
    count: int = 0
    # (frame_id, child_frame_id or None): messages with that wrong pair
    wrong: Counter[tuple[str, str | None]] = field(default_factory=Counter)

    def add(self, msg: Any) -> None:
        self.count += 1
        frame = msg.header.frame_id
        child = getattr(msg, 'child_frame_id', None) if self.expected_child is not None else None
        if frame != self.expected_frame or child != self.expected_child:
            self.wrong[(frame, child)] += 1

    @property
    def wrong_count(self) -> int:
        return sum(self.wrong.values())

    def problems(self) -> list[str]:
        lines = []
        for (frame, child), n in self.wrong.most_common():
            what = []
            if frame != self.expected_frame:
                what.append(f'`header.frame_id` {frame!r} (expected {self.expected_frame!r})')
            if child != self.expected_child:
                what.append(f'`child_frame_id` {child!r} (expected {self.expected_child!r})')
            lines.append(f'{self.topic}: {n} of {self.count} messages have '
                         f'{" and ".join(what)}')
        return lines


@dataclass
class NodeStatus:
    """The last ``/diagnostics`` status of one node, and its last WARN/ERROR message.

    A problem: the last status is WARN/ERROR, or a trouble counter (:func:`is_trouble_counter`)
    is > 0 (with the last WARN/ERROR message, if any). A WARN that cleared without counting
    trouble (e.g. ``waiting for ...`` at start-up) is not one."""

    name: str
    level: int = OK
    message: str = ''
    counters: dict[str, int] = field(default_factory=dict)
    gate_probability: float | None = None
    last_warning: tuple[int, str] | None = None  # (level, message)

    def add(self, status: Any) -> None:
        # A byte field: an int from a bag (rosbags), one-byte bytes from rclpy.
        level = status.level
        self.level = level[0] if isinstance(level, bytes | bytearray) else int(level)
        self.message = status.message
        self.counters = {}
        self.gate_probability = None
        for kv in status.values:
            with contextlib.suppress(ValueError):
                if kv.key == 'gate_probability':
                    self.gate_probability = float(kv.value)
                else:
                    self.counters[kv.key] = int(kv.value)
        if self.level in (WARN, ERROR):
            self.last_warning = (self.level, self.message)

    @property
    def trouble(self) -> dict[str, int]:
        return {k: v for k, v in sorted(self.counters.items())
                if v > 0 and is_trouble_counter(k) and not self._expected_rejections(k, v)}

    def _expected_rejections(self, key: str, count: int) -> bool:
        """``key`` counts gate rejections, no more than a consistent filter's gate makes."""
        if not key.endswith(GATE_REJECTED) or self.gate_probability is None:
            return False
        fused = self.counters.get(key.removesuffix(GATE_REJECTED) + '.fused')
        return fused is not None and count <= expected_gate_rejections_bound(
            fused + count, self.gate_probability)

    def problems(self) -> list[str]:
        lines = []
        if self.level in (WARN, ERROR):
            lines.append(f'{self.name}: last status {LEVEL_NAME[self.level]} '
                         f'"{self.message}"')
        trouble = self.trouble
        if trouble:
            counts = ', '.join(f'`{k}` = {v}' for k, v in trouble.items())
            line = f'{self.name}: {counts}'
            if self.level not in (WARN, ERROR) and self.last_warning is not None:
                level, message = self.last_warning
                line += f' (last {LEVEL_NAME[level]}: "{message}")'
            lines.append(line)
        return lines


@dataclass
class Checks:
    """Frame checks of the topics compared with truth, and each node's last status."""

    frames: dict[str, FrameCheck] = field(default_factory=dict)
    nodes: dict[str, NodeStatus] = field(default_factory=dict)

    def add_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            self.nodes.setdefault(status.name, NodeStatus(status.name)).add(status)

    def problems(self) -> list[str]:
        return [*(line for c in self.frames.values() for line in c.problems()),
                *(line for n in sorted(self.nodes.values(), key=lambda n: n.name)
                  for line in n.problems())]
