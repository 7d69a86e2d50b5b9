"""A recorded rig run as stamped series: read a bag once, deserialise the topics a report plots.

Messages are deserialised with the rosbags Jazzy type store (no ROS installation needed). Every
topic is counted; for types that start with a ``std_msgs/Header`` the stamp is read straight from
the CDR bytes, so rates are over rig time as well as over receive time. A topic the report
plots that is absent, empty or of another type is listed in :attr:`RunData.missing`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trackerpose_ros.bag.msgtypes import first_field_type, typestore
from trackerpose_ros.bag.reading import Bag
from trackerpose_ros.cdr import header_stamp_ns as cdr_stamp_ns
from trackerpose_ros.core.spherical import spherical_to_cartesian
from trackerpose_ros.report.checks import (
    DIAGNOSTICS_TOPIC,
    DIAGNOSTICS_TYPE,
    EXPECTED_FRAMES,
    Checks,
    FrameCheck,
)
from trackerpose_ros.report.series import COVARIANCE_LABELS, NS_PER_S, Series, rate_hz

NAN = float('nan')
XYZ = ('x', 'y', 'z')
HEAD_AXES = ('azimuth', 'elevation')
HEADER = 'std_msgs/msg/Header'
# Stamps of one clock span at most this many times the topic's receive span (at least 1 s): rig
# time runs at most this much faster than the recorder's clock. A wider span mixes clocks, e.g.
# wall time (~1.8e9 s) among rig-time stamps (~1 s).
CLOCK_SPAN_FACTOR = 1000


def _position(msg: Any) -> tuple[float, float, float]:
    p = msg.point if hasattr(msg, 'point') else msg.pose.pose.position
    return p.x, p.y, p.z


# Row-major indices of xx, xy, xz, yy, yz, zz in a 6 × 6 pose covariance (geometry_msgs).
_POSITION_COVARIANCE = (0, 1, 2, 7, 8, 14)


def _position_with_covariance(msg: Any) -> tuple[float, ...]:
    """Position and its covariance (``series.COVARIANCE_LABELS``) of an Odometry or a
    PoseWithCovarianceStamped."""
    covariance = msg.pose.covariance
    return (*_position(msg), *(float(covariance[i]) for i in _POSITION_COVARIANCE))


def _by_name(names: Sequence[str], values: Sequence[float], wanted: Sequence[str]) -> list[float]:
    index = {name: i for i, name in enumerate(names)}
    return [float(values[index[w]]) if w in index and index[w] < len(values) else NAN
            for w in wanted]


def _spherical_point(msg: Any) -> np.ndarray:
    distance, azimuth, elevation = _by_name(msg.name, msg.position,
                                            ('distance', 'azimuth', 'elevation'))
    return spherical_to_cartesian(distance, azimuth, elevation)


def _effort(msg: Any) -> list[float]:
    return _by_name(msg.name, msg.effort, HEAD_AXES)


@dataclass(frozen=True)
class Quantity:
    """A quantity the report plots: where it comes from and how to read it from a message."""

    key: str
    topic: str
    msgtype: str
    what: str
    labels: tuple[str, ...]
    unit: str
    read: Callable[[Any], Sequence[float]]


QUANTITIES: tuple[Quantity, ...] = (
    Quantity('truth', '/rig/truth/odom', 'nav_msgs/msg/Odometry', 'ground-truth SMR position',
             XYZ, 'm', _position),
    Quantity('measured', '/tracker/point', 'geometry_msgs/msg/PointStamped',
             'compensated tracker point', XYZ, 'm', _position),
    Quantity('spherical', '/tracker/spherical', 'sensor_msgs/msg/JointState',
             'raw spherical measurement (nominal index n0) in tracker coordinates', XYZ, 'm',
             _spherical_point),
    Quantity('point_cov', '/tracker/point_cov', 'geometry_msgs/msg/PoseWithCovarianceStamped',
             'compensated tracker point with its covariance', XYZ + COVARIANCE_LABELS, 'm',
             _position_with_covariance),
    Quantity('fused', '/fusion/odom', 'nav_msgs/msg/Odometry', 'EKF fused position',
             XYZ + COVARIANCE_LABELS, 'm', _position_with_covariance),
    Quantity('centroid', '/psd/centroid', 'geometry_msgs/msg/PointStamped',
             'PSD spot centroid (NaN without lock) and normalised signal', ('x', 'y', 'signal'),
             'm', _position),
    Quantity('voltage', '/tracker/head/command', 'sensor_msgs/msg/JointState',
             'motor voltage commands', HEAD_AXES, 'V', _effort),
    Quantity('current', '/tracker/head/joint_states', 'sensor_msgs/msg/JointState',
             'motor currents', HEAD_AXES, 'A', _effort),
    Quantity('temperature', '/env/temperature', 'sensor_msgs/msg/Temperature',
             'air temperature', ('temperature',), '°C', lambda m: (m.temperature,)),
    Quantity('pressure', '/env/pressure', 'sensor_msgs/msg/FluidPressure', 'air pressure',
             ('pressure',), 'Pa', lambda m: (m.fluid_pressure,)),
    Quantity('humidity', '/env/humidity', 'sensor_msgs/msg/RelativeHumidity',
             'relative humidity', ('humidity',), '1', lambda m: (m.relative_humidity,)),
    Quantity('illuminance', '/env/illuminance', 'sensor_msgs/msg/Illuminance',
             'ambient light at the PSD', ('illuminance',), 'lx', lambda m: (m.illuminance,)),
)
QUANTITY = {q.key: q for q in QUANTITIES}


@dataclass(frozen=True)
class TopicSummary:
    """Count of one topic; span of its ``header.stamp`` (types with a header) and receive times.

    ``stamp_rate_hz`` is over the header stamps, NaN when the type has none or they come from
    several clocks (:attr:`mixed_clocks`); ``receive_rate_hz`` over the recorder's receive times.
    """

    name: str
    msgtype: str
    count: int
    first_stamp_ns: int | None
    last_stamp_ns: int | None
    ordered: bool
    first_receive_ns: int | None
    last_receive_ns: int | None
    zero_stamps: int = 0

    @property
    def mixed_clocks(self) -> bool:
        """The stamps come from several clocks (publishers on different clocks, e.g.
        ``/diagnostics``: ``trigger_clock`` stamps wall time, other nodes rig time, and some
        stamp 0 before the clock starts): they do not increase in receive order, or some are 0
        and others not, or they span orders of magnitude more than the receive times
        (:data:`CLOCK_SPAN_FACTOR`). ``False`` for a type without a header."""
        if self.first_stamp_ns is None or self.last_stamp_ns is None:
            return False
        if not self.ordered or 0 < self.zero_stamps < self.count:
            return True
        received = (self.last_receive_ns or 0) - (self.first_receive_ns or 0)
        return (self.last_stamp_ns - self.first_stamp_ns
                > CLOCK_SPAN_FACTOR * max(received, NS_PER_S))

    @property
    def stamp_rate_hz(self) -> float:
        if self.mixed_clocks:
            return NAN
        return rate_hz(self.count, self.first_stamp_ns, self.last_stamp_ns)

    @property
    def receive_rate_hz(self) -> float:
        return rate_hz(self.count, self.first_receive_ns, self.last_receive_ns)


@dataclass
class RunData:
    """What a bag holds for the report."""

    path: Path
    storage_id: str
    start_ns: int
    end_ns: int
    topics: list[TopicSummary]
    series: dict[str, Series] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)
    checks: Checks = field(default_factory=Checks)

    def has(self, *keys: str) -> bool:
        return all(k in self.series for k in keys)


def _has_header(msgtype: str) -> bool:
    return first_field_type(msgtype) == HEADER


class _TopicTally:
    def __init__(self, name: str, msgtype: str) -> None:
        self.name, self.msgtype = name, msgtype
        self.has_header = _has_header(msgtype)
        self.count = 0
        self.stamps: list[int | None] = [None, None]
        self.received: list[int | None] = [None, None]
        self.ordered = self.has_header
        self.zero_stamps = 0

    def add(self, time_ns: int, data: bytes) -> None:
        self.count += 1
        self.received = [self.received[0] if self.count > 1 else time_ns, time_ns]
        if self.has_header:
            t = cdr_stamp_ns(data)
            self.zero_stamps += t == 0
            if self.stamps[1] is not None and t < self.stamps[1]:
                self.ordered = False
            first = t if self.stamps[0] is None else min(self.stamps[0], t)
            self.stamps = [first, t if self.stamps[1] is None else max(self.stamps[1], t)]

    def summary(self) -> TopicSummary:
        return TopicSummary(self.name, self.msgtype, self.count, *self.stamps, self.ordered,
                            *self.received, zero_stamps=self.zero_stamps)


def read_run(path: str | Path) -> RunData:
    """Read a recorded run (bag folder, ``.mcap`` or ``.db3``).

    Raises
    ------
    BagError
        The bag cannot be opened or read.
    """
    store = typestore()
    with Bag(path) as bag:
        types = {name: topic.msgtype for name, topic in bag.topics.items()}
        tallies = {name: _TopicTally(name, msgtype) for name, msgtype in types.items()}
        wanted: dict[str, Quantity] = {}
        missing: dict[str, str] = {}
        for q in QUANTITIES:
            if q.topic not in types:
                missing[q.key] = f'{q.topic} not in the bag'
            elif types[q.topic] != q.msgtype:
                missing[q.key] = f'{q.topic} has type {types[q.topic]}, expected {q.msgtype}'
            else:
                wanted[q.topic] = q
        samples: dict[str, tuple[list[int], list]] = {q.key: ([], []) for q in wanted.values()}
        checks = Checks({topic: FrameCheck(topic, *frames)
                         for topic, frames in EXPECTED_FRAMES.items() if topic in wanted})
        diagnostics = types.get(DIAGNOSTICS_TOPIC) == DIAGNOSTICS_TYPE
        for topic, time_ns, data in bag.messages():
            tallies[topic].add(time_ns, data)
            if diagnostics and topic == DIAGNOSTICS_TOPIC:
                checks.add_diagnostics(store.deserialize_cdr(data, DIAGNOSTICS_TYPE))
            q = wanted.get(topic)
            if q is not None:
                msg = store.deserialize_cdr(data, q.msgtype)
                if topic in checks.frames:
                    checks.frames[topic].add(msg)
                stamps, values = samples[q.key]
                stamps.append(cdr_stamp_ns(data))
                values.append(q.read(msg))
        run = RunData(Path(path), bag.storage_id, bag.start_ns, bag.end_ns,
                      [t.summary() for t in tallies.values()], missing=missing, checks=checks)
    for key, (stamps, values) in samples.items():
        q = QUANTITY[key]
        if stamps:
            run.series[key] = Series.from_samples(stamps, values, q.labels, q.unit)
        else:
            run.missing[key] = f'{q.topic} has no messages'
    return run
