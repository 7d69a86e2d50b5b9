"""Sampling on the hardware trigger: how every sensor node takes and delivers its samples.

A sensor subscribes to ``/rig/trigger``, takes a sample on every ``decimation``-th trigger (its
rate divides the trigger rate), holds it for its emulated transport delay and publishes it stamped
with the trigger instant it was taken at (``hardware_sync``) or with the rig time of publication.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import TimeReference

from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.core.clock import RigTiming, TriggerClock
from trackerpose_ros.core.transport import LinkParams, SensorSchedule
from trackerpose_ros.nodes.diagnostics import Diagnostics
from trackerpose_ros.nodes.params import ParameterError, declare_dataclass
from trackerpose_ros.nodes.qos import TRIGGER_QOS

# Wall time without a trigger (after the first) that counts as a stalled rig clock. Above the
# trigger clock's default lockstep_timeout_s (2 s): a lockstep trigger may wait that long for the
# outputs of the one before (at 1 s a normal run now and then counted a stall, walkthrough); a
# lockstep stall is the trigger clock's to count (lockstep_timeouts).
TRIGGER_TIMEOUT_S = 3.0


class TriggerInput:
    """Subscribes to ``/rig/trigger``, checks the stamp grid and calls ``on_trigger(k, t_k_ns)``.

    Off-grid stamps are rejected; repeated or older triggers are counted and skipped; gaps are
    counted as missed triggers. No trigger for ``TRIGGER_TIMEOUT_S`` of wall time after the first
    (a stalled rig clock) is counted as ``trigger_timeouts`` and raises a WARN alarm on
    ``/diagnostics`` until triggers come again; the end of a run is not: the trigger clock then
    moves the rig time (``/clock``, under ``use_sim_time``) past the last trigger, where a
    stalled clock leaves it at the last trigger, and its publisher goes.
    """

    def __init__(self, node: Node, timing: RigTiming, diagnostics: Diagnostics,
                 on_trigger: Callable[[int, int], None]) -> None:
        self.clock = TriggerClock(timing)
        self._rig_clock = node.get_clock()
        self._diagnostics = diagnostics
        self._on_trigger = on_trigger
        self.last_index: int | None = None
        self._last_stamp_ns = 0
        self._last_wall_s: float | None = None
        node.create_timer(TRIGGER_TIMEOUT_S / 4, self._watch,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Raw: only the stamp is needed (saves deserialising 1000 messages a second per node).
        self._subscription = node.create_subscription(TimeReference, '/rig/trigger',
                                                      self._callback, TRIGGER_QOS, raw=True)

    def _watch(self) -> None:
        if self._last_wall_s is None or 'trigger' in self._diagnostics.alarms:
            return
        if time.monotonic() - self._last_wall_s > TRIGGER_TIMEOUT_S and not self._run_ended():
            self._diagnostics.count('trigger_timeouts')
            self._diagnostics.alarm('trigger', f'no trigger for {TRIGGER_TIMEOUT_S:g} s after '
                                    f'trigger {self.last_index} (rig clock stalled?)')

    def _run_ended(self) -> bool:
        """Whether the silence is the end of the run (or a trigger clock that died: the rig
        reports that), not a stall."""
        if self._rig_clock.ros_time_is_active \
                and self._rig_clock.now().nanoseconds > self._last_stamp_ns:
            return True  # the final /clock: the rig time went on without a trigger
        return self._subscription.get_publisher_count() == 0

    def _callback(self, raw: bytes) -> None:
        self._last_wall_s = time.monotonic()
        self._diagnostics.clear('trigger')
        t_ns = header_stamp_ns(raw)
        k = self.clock.index_of(t_ns)
        if k is None:
            self._diagnostics.reject('trigger', f'stamp {t_ns} ns is not on the trigger grid')
            return
        if self.last_index is not None and k <= self.last_index:
            self._diagnostics.count('triggers_out_of_order')
            return
        if self.last_index is not None and k > self.last_index + 1:
            self._diagnostics.count('triggers_missed', k - self.last_index - 1)
        self.last_index = k
        self._last_stamp_ns = t_ns
        self._diagnostics.set('last_trigger_index', k)
        self._on_trigger(k, t_ns)


class SensorLink:
    """Decimation, transport delay and stamping of one sensor stream (a :class:`SensorSchedule`).

    Parameters
    ----------
    node : Node
        Declares ``transport_delay_samples`` and ``hardware_sync`` on it.
    timing : RigTiming
        The rig's trigger rate and start time.
    rate_hz : float
        Sensor rate; must divide the trigger rate.
    diagnostics : Diagnostics
        Where trigger problems are counted.
    take : callable ``(k, tau_s) -> sample``
        Takes the sample of trigger ``k`` (scenario time ``tau_s``).
    deliver : callable ``(sample, stamp_ns) -> None``
        Publishes a sample with its stamp.
    """

    def __init__(self, node: Node, timing: RigTiming, rate_hz: float, diagnostics: Diagnostics,
                 take: Callable[[int, float], Any], deliver: Callable[[Any, int], None]) -> None:
        self.link = declare_dataclass(node, LinkParams)
        self.trigger = TriggerInput(node, timing, diagnostics, self._on_trigger)
        try:
            decimation = self.trigger.clock.decimation(rate_hz)
        except ValueError as exc:
            raise ParameterError(f'parameter rate_hz: {exc}') from None
        self.schedule = SensorSchedule(self.link, decimation)
        self._take = take
        self._deliver = deliver
        diagnostics.set('transport_delay_samples', self.link.transport_delay_samples)
        diagnostics.set('hardware_sync', self.link.hardware_sync)

    def _take_at(self, k: int) -> Any:
        return self._take(k, self.trigger.clock.scenario_time_s(k))

    def _on_trigger(self, k: int, t_ns: int) -> None:
        for stamp_index, sample in self.schedule.on_trigger(k, self._take_at):
            self._deliver(sample, self.trigger.clock.stamp_ns(stamp_index))
