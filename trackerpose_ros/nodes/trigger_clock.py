"""``trigger_clock``: the rig's hardware trigger (``/rig/trigger``) and rig time (``/clock``).

Realtime mode paces trigger k at wall time ``start + k / (rate × real_time_factor)`` from its own
thread (late triggers are issued at once, so the stamp grid has no holes). Lockstep mode issues
trigger k+1 only when every ``lockstep_wait_topics`` output stamped ``t_k`` has arrived, so a run
is deterministic whatever the machine load; with ``lockstep_max_real_time_factor`` > 0 also not
before ``start + k / (rate × lockstep_max_real_time_factor)`` (paced lockstep).
"""

from __future__ import annotations

import importlib
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import TimeReference

from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.core.clock import (
    NS_PER_S,
    LockstepBarrier,
    RigTiming,
    TriggerClock,
    TriggerClockParams,
)
from trackerpose_ros.nodes.convert import time_msg
from trackerpose_ros.nodes.diagnostics import ERROR, WARN, Diagnostics
from trackerpose_ros.nodes.params import declare_dataclass
from trackerpose_ros.nodes.qos import MATCH_SETTLE_S, STREAM_QOS, TRIGGER_QOS
from trackerpose_ros.nodes.runner import main_for

# After the last trigger, a pipelined output that has not come within this long of the previous
# arrival is taken as never coming (its inputs were in flight when the run ended).
DRAIN_SETTLE_S = 1.0
# How long the end of a run waits for the last triggers' acknowledgements before the trigger
# publisher goes [s of wall time]: a trigger the transport dropped is resent until then. Readers
# acknowledge on the writer's heartbeat, every 0.1 s with the rig's Fast DDS profile
# (middleware.DDS_PROFILE; 3 s without it, when this wait is in effect a sleep and a reader that
# missed one of the last triggers misses it for good). It must stay well below the consumers'
# stall watchdog (nodes.sampling.TRIGGER_TIMEOUT_S): when it was 1 s, the two raced and a
# consumer now and then called the end of a run a stall.
END_OF_RUN_ACK_S = 0.25


class TriggerClockNode(Node):
    def __init__(self) -> None:
        super().__init__('trigger_clock')
        # The source of rig time never follows /clock itself.
        self.set_parameters([Parameter('use_sim_time', value=False)])
        self.timing = declare_dataclass(self, RigTiming)
        self.params = declare_dataclass(self, TriggerClockParams)
        self.clock = TriggerClock(self.timing)
        self.clock_decimation = max(1, round(self.timing.trigger_rate_hz
                                             / self.params.clock_rate_hz))
        self.done = False
        self.exit_code = 0
        self.diagnostics = Diagnostics(self, 'fpga_trigger')
        self.trigger_pub = self.create_publisher(TimeReference, '/rig/trigger', TRIGGER_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', TRIGGER_QOS)
        self.barrier = LockstepBarrier(self.params.lockstep_wait_topics,
                                       self.params.lockstep_pipelined_topics)
        self._arrival = threading.Condition()
        self._last_output_ns: dict[str, int] = {}  # each lockstep topic's newest stamp
        self._subscribed: dict[str, Subscription] = {}
        self._waiting_topics = (set(self.params.lockstep_wait_topics)
                                if self.params.mode == 'lockstep' else set())
        if self._waiting_topics:
            self._subscribe_timer = self.create_timer(
                0.05, self._subscribe_outputs, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # The lockstep wait topics only in lockstep mode: realtime does not wait for them.
        lockstep = (f', lockstep on {list(self.params.lockstep_wait_topics)}'
                    if self.params.mode == 'lockstep' else '')
        self.get_logger().info(
            f'{self.params.mode} trigger at {self.timing.trigger_rate_hz:g} Hz, /clock at '
            f'{self.timing.trigger_rate_hz / self.clock_decimation:g} Hz, duration '
            f'{self.params.duration_s:g} s{lockstep}')
        self._thread = threading.Thread(target=self._run, name='trigger', daemon=True)
        self._thread.start()

    def _subscribe_outputs(self) -> None:
        """Subscribe to each lockstep output once its publisher shows its type in the graph."""
        types = dict(self.get_topic_names_and_types())
        for topic in sorted(self._waiting_topics - self._subscribed.keys()):
            if topic not in types:
                continue
            package, _, name = types[topic][0].partition('/msg/')
            msg_type = getattr(importlib.import_module(f'{package}.msg'), name)
            # Raw: only the header stamp is needed, no deserialisation.
            self._subscribed[topic] = self.create_subscription(
                msg_type, topic, lambda raw, t=topic: self._on_output(t, raw), STREAM_QOS,
                raw=True)
        if self._subscribed.keys() >= self._waiting_topics:
            self._subscribe_timer.cancel()

    def _on_output(self, topic: str, raw: bytes) -> None:
        stamp_ns = header_stamp_ns(raw)
        with self._arrival:
            self._last_output_ns[topic] = max(stamp_ns, self._last_output_ns.get(topic, stamp_ns))
            if not self.barrier.arrive(topic, stamp_ns):
                self.diagnostics.count('future_stamps')
            self._arrival.notify()

    def _stamp_hints(self, missing: set[str], stamp_ns: int | None,
                     previous_ns: int | None) -> str:
        """Why a lockstep output may be missing: it comes, but stamped before the trigger it is
        awaited for (a node of your own stamping with its clock's now(), which under
        use_sim_time is the 100 Hz /clock, instead of the trigger instant t_k)."""
        hints = []
        for topic in sorted(missing):
            awaited = previous_ns if topic in self.barrier.pipelined else stamp_ns
            last = self._last_output_ns.get(topic)
            if awaited is not None and last is not None and last < awaited:
                behind = round((awaited - last) * self.timing.trigger_rate_hz / NS_PER_S)
                hints.append(f'{topic} comes, its newest stamped {behind} trigger(s) before the '
                             'awaited one: it must carry the instant t_k of the trigger it '
                             'answers (CONTRACT: Time), not the node clock\'s now()')
        return '; ' + '; '.join(hints) if hints else ''

    def _unmatched_outputs(self) -> list[str]:
        """Lockstep outputs not yet subscribed, or whose subscription has no matched
        publisher: an output of trigger 0 published before the match would be lost (a 2 s
        lockstep stall at trigger 0)."""
        return sorted(topic for topic in self._waiting_topics
                      if topic not in self._subscribed
                      or self._subscribed[topic].get_publisher_count() == 0)

    def _wait_for_graph(self) -> bool:
        """Until the trigger publisher has matched ``wait_for_subscribers`` subscriptions and
        every lockstep output subscription a publisher."""
        deadline = time.monotonic() + self.params.start_timeout_s
        while time.monotonic() < deadline and not self.done:
            subscribers = self.trigger_pub.get_subscription_count()
            if subscribers >= self.params.wait_for_subscribers and not self._unmatched_outputs():
                # The subscribers match this publisher a few ms after it matched them: trigger 0
                # sent before that would be lost to them.
                time.sleep(MATCH_SETTLE_S)
                return True
            time.sleep(0.02)
        self.get_logger().error(
            f'start timeout: {self.trigger_pub.get_subscription_count()} of '
            f'{self.params.wait_for_subscribers} /rig/trigger subscribers, no publisher yet on '
            f'{self._unmatched_outputs()}')
        return False

    def _publish(self, k: int) -> None:
        with self._arrival:
            self.barrier.issue(self.clock.stamp_ns(k))
        stamp = time_msg(self.clock.stamp_ns(k))
        if k % self.clock_decimation == 0:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        msg = TimeReference(time_ref=stamp, source='fpga_trigger')
        msg.header.stamp = stamp
        self.trigger_pub.publish(msg)

    def _wait_lockstep(self, k: int | None, previous: int | None) -> None:
        """Until the direct outputs of trigger ``k`` and the pipelined ones of ``previous`` are
        in (``None``: none due), or the lockstep timeout."""
        stamp = None if k is None else self.clock.stamp_ns(k)
        previous_ns = None if previous is None or previous < 0 else self.clock.stamp_ns(previous)
        deadline = time.monotonic() + self.params.lockstep_timeout_s
        with self._arrival:
            while not self.barrier.complete(stamp, previous_ns):
                if self.done:
                    return  # stopped (SIGINT): the nodes are stopping too, no stall
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    self.diagnostics.count('lockstep_timeouts')
                    self.diagnostics.status(WARN, f'lockstep stall at trigger {k}')
                    missing = self.barrier.missing(stamp, previous_ns)
                    self.get_logger().warning(
                        f'lockstep: no {sorted(missing)} '
                        f'for trigger {k} (pipelined: {previous}) '
                        f'after {self.params.lockstep_timeout_s:g} s; going on'
                        f'{self._stamp_hints(missing, stamp, previous_ns)}',
                        throttle_duration_sec=5.0)
                    return
                self._arrival.wait(remaining)

    def _drain_pipelined(self, first: int, last: int) -> None:
        """After the last trigger: wait for the pipelined outputs of triggers ``first … last``
        while they keep coming (for a settle time of ``DRAIN_SETTLE_S`` at most, within the
        lockstep timeout). With delayed sensors the last ones never come: their samples were
        still in flight when the run ended; that is reported, not counted as a stall."""
        deadline = time.monotonic() + self.params.lockstep_timeout_s
        missing = list(range(first, last + 1))
        with self._arrival:
            while missing:
                if self.barrier.complete(None, self.clock.stamp_ns(missing[0])):
                    missing.pop(0)
                    continue
                remaining = min(deadline - time.monotonic(), DRAIN_SETTLE_S)
                if remaining <= 0 or self.done or not self._arrival.wait(remaining):
                    break
        if missing:
            self.get_logger().info(
                f'{sorted(self.barrier.pipelined)} of the last {len(missing)} triggers did not '
                f'come (their inputs were still in flight when the run ended)')

    def _run(self) -> None:
        if not self._wait_for_graph():
            self.exit_code = 1
            self.diagnostics.status(ERROR, 'start timeout')
            self.done = True
            return
        lockstep = self.params.mode == 'lockstep' and self.barrier.topics
        n_triggers = round(self.params.duration_s * self.timing.trigger_rate_hz)
        pace = self.params.lockstep_max_real_time_factor if lockstep \
            else self.params.real_time_factor
        wall_period_s = 1.0 / (self.timing.trigger_rate_hz * pace) if pace > 0.0 else None
        lag = self.params.lockstep_pipeline_triggers
        start = time.perf_counter()
        k = 0
        while not self.done and (n_triggers == 0 or k < n_triggers):
            if wall_period_s is not None:
                delay = start + k * wall_period_s - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            self._publish(k)
            self.diagnostics.set('trigger_index', k)
            if lockstep:
                self._wait_lockstep(k, k - lag if self.barrier.pipelined else None)
            k += 1
        if n_triggers:
            # The end of the run, told to the trigger consumers twice (nodes.sampling): the
            # rig time moves past the last trigger with no trigger there (a stalled clock
            # leaves it at the last trigger), and the trigger publisher goes. The first is
            # what they rely on: a publisher's going reached another process only after more
            # than 0.75 s now and then (CI). Both come before the drain: waiting for pipelined
            # outputs that never come takes up to DRAIN_SETTLE_S, which adds to the silence
            # the consumers' watchdog sees. The final rig time also brings every node's clock
            # to the end.
            self.clock_pub.publish(ClockMsg(clock=time_msg(self.clock.stamp_ns(k))))
            self.trigger_pub.wait_for_all_acked(Duration(seconds=END_OF_RUN_ACK_S))
            self.destroy_publisher(self.trigger_pub)
        if lockstep and self.barrier.pipelined and k:
            self._drain_pipelined(max(k - lag, 0), k - 1)
        elapsed = time.perf_counter() - start
        self.diagnostics.set('achieved_rate_hz', f'{k / max(elapsed, 1e-9):.1f}')
        self.get_logger().info(f'{k} triggers in {elapsed:.2f} s wall '
                               f'({k / max(elapsed, 1e-9):.1f} triggers/s)')
        if n_triggers:
            self.done = True

    def close(self) -> None:
        self.done = True
        with self._arrival:
            self._arrival.notify_all()  # a lockstep wait in progress ends now
        self._thread.join(timeout=2.0)


main = main_for(TriggerClockNode, 'trigger_clock')

if __name__ == '__main__':
    main()
