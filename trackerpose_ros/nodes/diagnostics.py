"""Per-node status on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, at least 1 Hz).

Counters and values are kept by the node's callbacks; a steady-clock timer publishes them once
per wall second, so a stalled rig clock is still reported. Values a node derives from its state
rather than sets in its callbacks come from its ``refresh`` hook, called right before every
publication, so each message is current as of its publication. :meth:`Diagnostics.close`
publishes once more when the node stops, so the last counters of a run are not lost. An alarm
(``alarm(key, message)`` until ``clear(key)``) raises the published level to at least WARN and
leads the message, whatever status the node sets meanwhile.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from trackerpose_ros.nodes.qos import STATUS_QOS

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


class Diagnostics:
    """Counters, values and a status level, published as one ``DiagnosticStatus``.

    Parameters
    ----------
    node : Node
        The owning node; its name is the status name.
    hardware_id : str
        The emulated device (e.g. ``'psd'``, ``'imu'``).
    period_s : float
        Wall-clock publication period.
    refresh : callable, optional
        Called right before every publication (on the node's executor, or in :meth:`close`)
        to bring values and status up to date.
    """

    def __init__(self, node: Node, hardware_id: str, period_s: float = 1.0,
                 refresh: Callable[[], None] | None = None) -> None:
        self._node = node
        self._hardware_id = hardware_id
        self._refresh = refresh
        self.counters: Counter[str] = Counter()
        self.values: dict[str, str] = {}
        self.level = OK
        self.message = 'ok'
        self.alarms: dict[str, str] = {}
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', STATUS_QOS)
        self._timer = node.create_timer(period_s, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] += n

    def set(self, key: str, value: object) -> None:
        self.values[key] = str(value)

    def status(self, level: int, message: str) -> None:
        self.level = level
        self.message = message

    def alarm(self, key: str, message: str) -> None:
        self.alarms[key] = message

    def clear(self, key: str) -> None:
        self.alarms.pop(key, None)

    def reject(self, key: str, detail: str) -> None:
        """Count a rejected input and log it, throttled (bad input never crashes a node)."""
        self.count(f'rejected_{key}')
        self._node.get_logger().warning(f'rejected {key}: {detail}', throttle_duration_sec=5.0)

    def publish(self) -> None:
        if self._refresh is not None:
            self._refresh()
        level, message = self.level, self.message
        if self.alarms:
            level, message = max(level, WARN), '; '.join([*self.alarms.values(), message])
        status = DiagnosticStatus(level=level, name=self._node.get_fully_qualified_name(),
                                  message=message, hardware_id=self._hardware_id)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        status.values += [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)

    def close(self) -> bool:
        """The node stops: publish the final values once more (``refresh`` first); once (the
        node runner calls it for every node). True if published: then :meth:`wait_acked`
        before the node is destroyed, or a reader may never get it."""
        if self._timer.is_canceled():
            return False
        self._timer.cancel()
        if not self._node.context.ok():
            return False
        self.publish()
        return True

    def wait_acked(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` until every reliable reader (a recorder, the rig) has
        acknowledged what was published."""
        return self._publisher.wait_for_all_acked(Duration(nanoseconds=round(timeout_s * 1e9)))
