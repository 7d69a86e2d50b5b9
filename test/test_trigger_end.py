"""A trigger consumer tells a stalled rig clock from the end of a run: no trigger for 3 s while
the trigger clock is still there raises the stall alarm; once it has gone, nothing does (every
normal run used to end with a false 'rig clock stalled?' WARN in each consumer)."""

import time

import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import TimeReference

from trackerpose_ros.nodes.convert import time_msg
from trackerpose_ros.nodes.qos import TRIGGER_QOS
from trackerpose_ros.nodes.sampling import TRIGGER_TIMEOUT_S

pytestmark = pytest.mark.integration

T0_NS, PERIOD_NS = 1_000_000_000, 1_000_000  # the default trigger grid (RigTiming)


def imu_status(probe) -> tuple[int, str]:
    """``(trigger_timeouts, message)`` of imu_publisher's newest /diagnostics status."""
    for msg in reversed(probe.messages('/diagnostics')):
        for status in msg.status:
            if status.name.endswith('imu_publisher'):
                values = {kv.key: kv.value for kv in status.values}
                return int(values.get('trigger_timeouts', 0)), status.message
    raise LookupError('no imu_publisher status yet')


class TriggerSource:
    """This test as the trigger clock: /rig/trigger (and with ``with_clock`` the rig time on
    /clock at each trigger, as the trigger clock publishes both) into imu_publisher."""

    def __init__(self, probe, ros_session, with_clock: bool) -> None:
        self.probe, self.session, self.k = probe, ros_session, 0
        self.trigger_pub = ros_session.call(ros_session.node.create_publisher, TimeReference,
                                            '/rig/trigger', TRIGGER_QOS)
        self.clock_pub = ros_session.call(ros_session.node.create_publisher, Clock, '/clock',
                                          10) if with_clock else None
        publishers = [p for p in (self.trigger_pub, self.clock_pub) if p is not None]
        probe.wait_until(lambda: all(p.get_subscription_count() > 0 for p in publishers),
                         timeout_s=30.0, what='imu_publisher subscribed')

    def trigger(self) -> None:
        """Trigger ``k`` (with the rig time at it)."""
        stamp = time_msg(T0_NS + self.k * PERIOD_NS)
        if self.clock_pub is not None:
            self.session.call(self.clock_pub.publish, Clock(clock=stamp))
        msg = TimeReference(time_ref=stamp, source='fpga_trigger')
        msg.header.stamp = stamp
        self.session.call(self.trigger_pub.publish, msg)
        self.k += 1

    def stall_and_recover(self) -> None:
        """Four triggers, a silence longer than the watchdog (counted once), two triggers (the
        alarm cleared)."""
        for _ in range(4):
            self.trigger()
        self.probe.wait_for('/imu/data', 2, timeout_s=10.0)
        time.sleep(TRIGGER_TIMEOUT_S + 0.6)
        self.probe.wait_until(lambda: imu_status(self.probe)[0] == 1, timeout_s=5.0,
                              what='the stall counted once')
        self.trigger()
        self.trigger()
        self.probe.wait_until(lambda: 'stalled' not in imu_status(self.probe)[1],
                              timeout_s=5.0, what='the stall alarm cleared by the next trigger')

    def silence_after_the_end(self) -> tuple[int, str]:
        """``imu_status`` two statuses after a silence longer than the watchdog."""
        time.sleep(TRIGGER_TIMEOUT_S + 0.6)
        seen = len(self.probe.messages('/diagnostics'))
        self.probe.wait_until(lambda: len(self.probe.messages('/diagnostics')) > seen + 1,
                              timeout_s=5.0, what='two more statuses')
        return imu_status(self.probe)


def test_a_gone_trigger_clock_is_the_end_of_a_run_not_a_stall(rig, probe, ros_session):
    probe.subscribe('/diagnostics')
    probe.subscribe('/imu/data')
    rig(nodes=['imu_publisher'])
    source = TriggerSource(probe, ros_session, with_clock=False)
    source.stall_and_recover()
    # The end: the trigger clock goes away; later nothing more is counted or raised.
    ros_session.call(ros_session.node.destroy_publisher, source.trigger_pub)
    timeouts, message = source.silence_after_the_end()
    assert timeouts == 1 and 'stalled' not in message, message


def test_rig_time_past_the_last_trigger_is_the_end_of_a_run(rig, probe, ros_session):
    """The trigger clock's final /clock (one period past its last trigger) tells the end of a
    run even while its publisher is still seen: a publisher's going took over 0.75 s to reach
    another process now and then, and the end of a normal run was counted as a stall (CI).
    A stall leaves the rig time at the last trigger (the first silence is counted)."""
    probe.subscribe('/diagnostics')
    probe.subscribe('/imu/data')
    rig(nodes=['imu_publisher'])
    source = TriggerSource(probe, ros_session, with_clock=True)
    source.stall_and_recover()
    # The end: the rig time one period past the last trigger, the publisher still there.
    ros_session.call(source.clock_pub.publish,
                     Clock(clock=time_msg(T0_NS + source.k * PERIOD_NS)))
    timeouts, message = source.silence_after_the_end()
    assert timeouts == 1 and 'stalled' not in message, message


def test_the_trigger_clock_goes_well_inside_the_stall_watchdog_after_its_last_trigger(
        rig, probe, ros_session):
    """The consumers count a silence over ``TRIGGER_TIMEOUT_S`` with the trigger publisher still
    there as a stall. Before, the trigger clock waited a full 1 s for acknowledgements (which
    these Fast DDS wheels send only on a heartbeat) before it went: the two raced, and now and
    then a consumer of a normal run counted a stall (seen in CI: robot_motion)."""
    triggers = 300
    probe.subscribe('/rig/trigger')
    rig(nodes=['trigger_clock', 'imu_publisher'], clock='realtime', duration_s=triggers / 1000)
    probe.wait_for('/rig/trigger', triggers, timeout_s=30.0)
    last_trigger_s = time.monotonic()
    while ros_session.call(ros_session.node.count_publishers, '/rig/trigger'):
        assert time.monotonic() - last_trigger_s < 10.0, 'the trigger publisher never went'
        time.sleep(0.01)
    gone_after_s = time.monotonic() - last_trigger_s
    # Half the watchdog: the consumers' own discovery of the publisher's going takes the rest.
    assert gone_after_s < TRIGGER_TIMEOUT_S / 2, gone_after_s
