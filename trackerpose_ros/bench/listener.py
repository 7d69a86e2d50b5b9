"""An outside listener on the rig's topics: the stamp and the receive time of every message.

Raw subscriptions (no deserialising: the stamp is read from the CDR bytes), reliable like the
rig's publishers, so what the listener misses the rig did not deliver. Receive times are this
process's ``perf_counter_ns``; a latency ``trigger → topic`` is the receive time of the topic's
message stamped ``t_k`` minus the receive time of the trigger ``t_k`` by the same listener.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping

import numpy as np

from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.orchestrator import (
    TRIGGER_TOPIC,
    RosSession,
    message_class,
    unmatched_subscriptions,
)


class StampListener:
    """Keeps ``(stamp_ns, receive_ns)`` of every message on ``topics`` (topic → type name)."""

    def __init__(self, session: RosSession, topics: Mapping[str, str], depth: int = 1000) -> None:
        self.session = session
        self.topics = dict(topics)
        self._depth = depth
        self._series: dict[str, tuple[list[int], list[int]]] = {t: ([], []) for t in topics}
        self._subscriptions: list = []
        self._lock = threading.Lock()

    def start(self) -> None:
        """Subscribe to every topic (before the rig starts, so nothing is missed)."""
        self.session.call(self._subscribe_all)

    def _subscribe_all(self) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic, type_name in self.topics.items():
            stamps, times = self._series[topic]
            self._subscriptions.append(self.session.node.create_subscription(
                message_class(type_name), topic, self._callback(stamps, times), qos, raw=True))

    def unmatched(self) -> list[str]:
        """Topics whose publishers in the graph this listener has not matched yet (call on the
        session thread; ``run_rig`` gives it to the rig, which starts the trigger clock only
        once it is empty, so the listener misses no first samples)."""
        return unmatched_subscriptions(self.session.node, self._subscriptions, 'bench listener')

    @staticmethod
    def _callback(stamps: list[int], times: list[int]):
        now = time.perf_counter_ns

        def on_message(raw: bytes) -> None:
            received = now()
            stamps.append(header_stamp_ns(raw))
            times.append(received)
        return on_message

    def series(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        """``(stamps_ns, receive_ns)`` of ``topic`` so far, in arrival order (int64 arrays)."""
        stamps, times = self._series[topic]
        n = min(len(stamps), len(times))
        return np.array(stamps[:n], dtype=np.int64), np.array(times[:n], dtype=np.int64)

    def count(self, topic: str) -> int:
        return len(self._series[topic][1])

    def wait_for_stamps(self, last_ns: Mapping[str, int], timeout_s: float) -> bool:
        """Wait until every topic of ``last_ns`` has delivered a message stamped at or after its
        value, at most ``timeout_s``; ``True`` if all have. A reliable reader delivers in order:
        a sample the transport dropped holds back all later ones until the writer's heartbeat
        has it resent (0.1 s with the rig's Fast DDS profile, 3 s by default), so the rig must
        stay up that long for the listener to get what it delivered."""
        deadline = time.monotonic() + timeout_s
        while True:
            if all(stamps and stamps[-1] >= last_ns[topic]
                   for topic, (stamps, _) in self._series.items() if topic in last_ns):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)

    def trigger_span_ns(self) -> tuple[int, int] | None:
        """Receive times of the first and last trigger, or ``None`` before two arrived."""
        times = self._series[TRIGGER_TOPIC][1]
        return (times[0], times[-1]) if len(times) >= 2 else None

    def latencies_ms(self, topic: str) -> np.ndarray:
        """Receive time of each first message of ``topic`` per stamp minus the receive time of
        the trigger with that stamp [ms] (stamps without a received trigger are left out)."""
        return trigger_latencies_ms(self.series(TRIGGER_TOPIC), self.series(topic))


def trigger_latencies_ms(trigger: tuple[np.ndarray, np.ndarray],
                         topic: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Latency [ms] of each stamp's first message of a topic after the trigger with that stamp,
    from ``(stamps_ns, receive_ns)`` of ``/rig/trigger`` and of the topic, both received by the
    same listener (stamps without a received trigger are left out)."""
    trig_stamps, trig_times = (np.asarray(a, dtype=np.int64) for a in trigger)
    stamps, times = (np.asarray(a, dtype=np.int64) for a in topic)
    stamps, first = np.unique(stamps, return_index=True)
    times = times[first]
    trig_stamps, trig_first = np.unique(trig_stamps, return_index=True)
    trig_times = trig_times[trig_first]
    index = np.searchsorted(trig_stamps, stamps)
    index = np.minimum(index, max(len(trig_stamps) - 1, 0))
    if len(trig_stamps) == 0:
        return np.zeros(0)
    matched = trig_stamps[index] == stamps
    return (times[matched] - trig_times[index[matched]]) * 1e-6


def grid_loss(stamps_ns: np.ndarray, t0_ns: int, period_ns: int, decimation: int,
              n_triggers: int) -> tuple[int, int]:
    """``(expected, lost)`` samples on the stamp grid ``t0 + k·period``, ``k % decimation == 0``,
    ``0 ≤ k < n_triggers``: expected stamps that never arrived."""
    expected = np.arange(0, n_triggers, decimation, dtype=np.int64) * period_ns + t0_ns
    return int(expected.size), int(np.count_nonzero(~np.isin(expected, stamps_ns)))
