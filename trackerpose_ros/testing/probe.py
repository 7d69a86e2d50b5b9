"""``probe``: subscribe to rig topics from a test and compare what arrives with ground truth.

Messages are kept per topic in arrival order. Stamps are integer nanoseconds (``header.stamp``), so
an estimate and ``/rig/truth/odom`` are matched exactly, trigger instant by trigger instant.
Subscriptions are RELIABLE like the rig's publishers (nothing lost, so series can be compared
message by message), BEST_EFFORT where the topic's publishers are.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from trackerpose_ros.graph import TOPIC_TYPES
from trackerpose_ros.orchestrator import (
    TRIGGER_TOPIC,
    RosSession,
    message_class,
    unmatched_subscriptions,
)

NS_PER_S = 1_000_000_000
TRUTH_TOPIC = '/rig/truth/odom'



@dataclass(frozen=True)
class PositionError:
    """Position error of an estimate against truth over the stamps both have."""

    rmse_m: float
    max_m: float
    count: int


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` of a message in integer nanoseconds."""
    stamp = msg.header.stamp
    return stamp.sec * NS_PER_S + stamp.nanosec


def odometry_fields(msg: Any) -> tuple[float, ...]:
    """Every number of a ``nav_msgs/Odometry`` (position, orientation, linear and angular
    velocity, then the pose and twist covariances: 85 values), to compare estimates exactly."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z,
            *msg.pose.covariance, *msg.twist.covariance)


def position_m(msg: Any) -> np.ndarray:
    """The position of an Odometry, PointStamped, PoseStamped or PoseWithCovarianceStamped."""
    if hasattr(msg, 'point'):
        p = msg.point
    elif hasattr(msg.pose, 'pose'):
        p = msg.pose.pose.position
    else:
        p = msg.pose.position
    return np.array([p.x, p.y, p.z])


def _window(stamps: Iterable[int], start_s: float | None, end_s: float | None) -> list[int]:
    low = -math.inf if start_s is None else round(start_s * NS_PER_S)
    high = math.inf if end_s is None else round(end_s * NS_PER_S)
    return sorted(s for s in stamps if low <= s <= high)


def position_errors(estimate_m: Mapping[int, Any], truth_m: Mapping[int, Any],
                    start_s: float | None = None, end_s: float | None = None) -> PositionError:
    """RMSE and maximum of the 3-D position error over the common stamps in [start_s, end_s].

    Parameters
    ----------
    estimate_m, truth_m : mapping
        Stamp [ns] to a position (3 values) [m].
    start_s, end_s : float, optional
        Window in rig time [s], inclusive; open when ``None``.
    """
    stamps = _window(set(estimate_m) & set(truth_m), start_s, end_s)
    if not stamps:
        raise ValueError(f'no common stamps of estimate ({len(estimate_m)}) and truth '
                         f'({len(truth_m)}) in the window [{start_s}, {end_s}] s')
    error = np.array([np.subtract(estimate_m[s], truth_m[s]) for s in stamps], dtype=float)
    norm = np.linalg.norm(error, axis=1)
    return PositionError(float(np.sqrt(np.mean(norm ** 2))), float(norm.max()), len(stamps))


def lock_fraction(centroid_xy: Mapping[int, Any], start_s: float | None = None,
                  end_s: float | None = None) -> float:
    """Share of centroid samples in the window with finite ``x`` and ``y`` (the spot is locked)."""
    stamps = _window(centroid_xy, start_s, end_s)
    if not stamps:
        raise ValueError(f'no centroid samples in the window [{start_s}, {end_s}] s')
    locked = sum(bool(np.all(np.isfinite(centroid_xy[s]))) for s in stamps)
    return locked / len(stamps)


class Probe:
    """Subscriptions of a test on the rig's topics.

    Parameters
    ----------
    session : RosSession
        The rclpy session (its executor thread runs the callbacks).
    timeout_s : float
        Default timeout of the ``wait_*`` methods and of type look-ups in the graph.
    """

    def __init__(self, session: RosSession, timeout_s: float = 10.0) -> None:
        self.session = session
        self.timeout_s = timeout_s
        self._messages: dict[str, list[Any]] = {}
        self._subscriptions: dict[str, Any] = {}
        self._arrived = threading.Condition()
        self._guards: list[Callable[[], None]] = []

    def add_guard(self, check: Callable[[], None]) -> None:
        """``check()`` runs while waiting and may raise (e.g. when a rig node died)."""
        self._guards.append(check)

    @property
    def trigger_subscriptions(self) -> int:
        """1 if this probe subscribes to ``/rig/trigger``."""
        return int(TRIGGER_TOPIC in self._messages)

    def _type_from_graph(self, topic: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            types = dict(self.session.call(self.session.node.get_topic_names_and_types))
            if types.get(topic):
                return types[topic][0]
            if time.monotonic() > deadline:
                raise TimeoutError(f'{topic} did not appear in the ROS graph within '
                                   f'{timeout_s:g} s; give its type (msg_type="pkg/msg/Type")')
            time.sleep(0.05)

    def _publishers_reliable(self, topic: str) -> bool:
        from rclpy.qos import ReliabilityPolicy
        infos = self.session.call(self.session.node.get_publishers_info_by_topic, topic)
        return all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)

    def subscribe(self, topic: str, msg_type: str | type | None = None, *,
                  reliable: bool | None = None, depth: int = 1000) -> None:
        """Start keeping the messages of ``topic`` (idempotent).

        ``msg_type`` is a class or ``'pkg/msg/Type'``; by default the contract's type, else the
        type the graph shows (waiting for the topic to appear). ``reliable`` by default follows
        the topic's current publishers (RELIABLE, as the rig publishes, when there are none yet);
        pass ``False`` for a best-effort publisher that appears later.
        """
        if topic in self._messages:
            return
        if msg_type is None:
            msg_type = TOPIC_TYPES.get(topic) or self._type_from_graph(topic, self.timeout_s)
        if reliable is None:
            reliable = self._publishers_reliable(topic)
        cls = message_class(msg_type) if isinstance(msg_type, str) else msg_type
        store: list[Any] = []

        def on_message(msg: Any) -> None:
            with self._arrived:
                store.append(msg)
                self._arrived.notify_all()

        def create() -> None:
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
            qos = QoSProfile(depth=depth, reliability=reliability)
            self._subscriptions[topic] = self.session.node.create_subscription(
                cls, topic, on_message, qos)

        self.session.call(create)
        self._messages[topic] = store

    def unmatched(self) -> list[str]:
        """Subscribed topics with a publisher in the graph that is not matched to this probe yet.

        Call on the session thread (the rig fixture passes it to the rig, which starts the trigger
        clock only once this is empty): a reliable subscription matched late misses the samples
        published before the match, and a short lockstep run can be over by then. Publishers
        whose QoS this subscription cannot match (best effort, for a reliable probe) are not
        waited for.
        """
        return unmatched_subscriptions(self.session.node, self._subscriptions.values(),
                                       'test probe')

    def _store(self, topic: str) -> list[Any]:
        """The message list of ``topic`` (subscribing first); never call it holding the lock."""
        self.subscribe(topic)
        return self._messages[topic]

    def messages(self, topic: str) -> list[Any]:
        """Every message received on ``topic`` so far, in arrival order (a copy)."""
        store = self._store(topic)
        with self._arrived:
            return list(store)

    def clear(self) -> None:
        """Forget every message received so far (subscriptions stay), e.g. between two runs."""
        with self._arrived:
            for store in self._messages.values():
                store.clear()

    def count(self, topic: str) -> int:
        store = self._store(topic)
        with self._arrived:
            return len(store)

    def latest(self, topic: str) -> Any:
        """The last message received on ``topic``; ``LookupError`` if none yet."""
        store = self._store(topic)
        with self._arrived:
            if not store:
                raise LookupError(f'no message on {topic} yet')
            return store[-1]

    def by_stamp(self, topic: str) -> dict[int, Any]:
        """Messages of ``topic`` keyed by ``header.stamp`` [ns] (a later duplicate wins)."""
        return {stamp_ns(m): m for m in self.messages(topic)}

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float | None = None,
                   what: str = 'condition') -> None:
        """Wait until ``predicate()`` is true; ``TimeoutError`` naming ``what`` otherwise."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        with self._arrived:
            while not predicate():
                for check in self._guards:
                    check()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f'{what} not reached within {timeout_s:g} s')
                self._arrived.wait(min(left, 0.2))

    def wait_for(self, topic: str, count: int = 1, timeout_s: float | None = None) -> list[Any]:
        """Wait until ``count`` messages of ``topic`` have arrived; return all received."""
        store = self._store(topic)
        self.wait_until(lambda: len(store) >= count, timeout_s,
                        f'{count} message(s) on {topic} (got {len(store)})')
        return self.messages(topic)

    def position_error(self, topic: str = '/fusion/odom', truth: str = TRUTH_TOPIC,
                       start_s: float | None = None, end_s: float | None = None) -> PositionError:
        """Position error of ``topic`` against ``truth`` over rig time [start_s, end_s]."""
        estimate, reference = (
            {s: position_m(m) for s, m in self._nonempty(t).items()} for t in (topic, truth))
        return position_errors(estimate, reference, start_s, end_s)

    def _nonempty(self, topic: str) -> dict[int, Any]:
        messages = self.by_stamp(topic)
        if not messages:
            raise ValueError(f'no message on {topic}: subscribe (probe.subscribe) before the '
                             f'rig runs')
        return messages

    def lock_fraction(self, topic: str = '/psd/centroid', start_s: float | None = None,
                      end_s: float | None = None) -> float:
        """Share of ``/psd/centroid`` samples in rig time [start_s, end_s] that are locked."""
        points = {s: (m.point.x, m.point.y) for s, m in self._nonempty(topic).items()}
        return lock_fraction(points, start_s, end_s)
