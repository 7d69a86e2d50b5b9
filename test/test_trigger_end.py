"""A trigger consumer tells a stalled rig clock from the end of a run: no trigger for 1 s while
the trigger clock is still there raises the stall alarm; once it has gone, nothing does (every
normal run used to end with a false 'rig clock stalled?' WARN in each consumer)."""

import time

import pytest
from sensor_msgs.msg import TimeReference

from trackerpose_ros.nodes.convert import time_msg
from trackerpose_ros.nodes.qos import TRIGGER_QOS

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


def test_a_gone_trigger_clock_is_the_end_of_a_run_not_a_stall(rig, probe, ros_session):
    probe.subscribe('/diagnostics')
    probe.subscribe('/imu/data')
    rig(nodes=['imu_publisher'])
    publisher = ros_session.call(ros_session.node.create_publisher, TimeReference,
                                 '/rig/trigger', TRIGGER_QOS)
    probe.wait_until(lambda: publisher.get_subscription_count() > 0, timeout_s=30.0,
                     what='imu_publisher subscribed to /rig/trigger')
    k = 0

    def trigger() -> None:
        nonlocal k
        stamp = T0_NS + k * PERIOD_NS
        msg = TimeReference(time_ref=time_msg(stamp), source='fpga_trigger')
        msg.header.stamp = time_msg(stamp)
        ros_session.call(publisher.publish, msg)
        k += 1

    for _ in range(4):
        trigger()
    probe.wait_for('/imu/data', 2, timeout_s=10.0)
    # Stalled: the trigger clock is there but sends nothing for 1.6 s.
    time.sleep(1.6)
    probe.wait_until(lambda: imu_status(probe)[0] == 1, timeout_s=5.0,
                     what='the stall counted once')
    trigger()
    trigger()
    probe.wait_until(lambda: 'stalled' not in imu_status(probe)[1], timeout_s=5.0,
                     what='the stall alarm cleared by the next trigger')
    # The end: the trigger clock goes away; 1.6 s later nothing more is counted or raised.
    ros_session.call(ros_session.node.destroy_publisher, publisher)
    time.sleep(1.6)
    seen = len(probe.messages('/diagnostics'))
    probe.wait_until(lambda: len(probe.messages('/diagnostics')) > seen + 1, timeout_s=5.0,
                     what='two more statuses')
    timeouts, message = imu_status(probe)
    assert timeouts == 1 and 'stalled' not in message, message
