"""``tracker_head`` as a real process, fed over topics by this test: per-sample status on
``/tracker/status``, good samples only on ``/tracker/spherical``, recovery after a beam break in
each distance mode, homing over ``/tracker/home``, and command waiting for lockstep. Each test
has its own ROS domain; every wait is on a condition, with a timeout."""

import contextlib
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, TimeReference
from std_srvs.srv import Trigger

from trackerpose_ros.core import motor
from trackerpose_ros.core.tracker_head import TrackerHeadParams, axis_motor_params
from trackerpose_ros.testing.domain import DomainLease

START_NS = 1_000_000_000
PERIOD_NS = 1_000_000
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def t_ns(k: int) -> int:
    return START_NS + k * PERIOD_NS


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Head:
    """The node under test in its own process, and this test's node talking to it."""

    def __init__(self, *params: str) -> None:
        self.lease = DomainLease(range(100, 201))
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.lease.domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        ros_args = [a for p in params for a in ('-p', p)]
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'trackerpose_ros.nodes.tracker_head', '--ros-args', *ros_args],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.lease.domain_id)
        self.node = Node('tracker_head_test', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, dict[int, object]] = {}
        for topic, kind in (('/tracker/status', DiagnosticArray),
                            ('/tracker/spherical', JointState),
                            ('/tracker/head/joint_states', JointState)):
            self.received[topic] = {}
            self.node.create_subscription(kind, topic, self._keeper(topic), QOS)
        self.diagnostics: list[dict[str, str]] = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, QOS)
        self.trigger_pub = self.node.create_publisher(TimeReference, '/rig/trigger', QOS)
        self.centroid_pub = self.node.create_publisher(PointStamped, '/psd/centroid', QOS)
        self.command_pub = self.node.create_publisher(JointState, '/tracker/head/command', QOS)
        self.home = self.node.create_client(Trigger, '/tracker/home')
        self.until(lambda: all(p.get_subscription_count() > 0 for p in (
            self.trigger_pub, self.centroid_pub, self.command_pub)) and all(
            s.get_publisher_count() > 0 for s in self.node.subscriptions),
            30.0, 'tracker_head to connect')
        # Seeing the head's writers does not mean they have matched our readers, and a writer
        # sends nothing to a reader it has not matched (CI, twice: the joint states of trigger 0
        # never came, even 0.2 s after we saw the head; a repeated trigger 0 is skipped by the
        # head, so resending cannot help). The head learns our readers from our participant's
        # endpoint announcements, a reliable stream it takes in order, and /diagnostics is the
        # reader we created last: once the head's /diagnostics reach us, it has matched the
        # readers before it too.
        self.until(lambda: self.diagnostics, 30.0, "the head's first /diagnostics")

    def _keeper(self, topic):
        def keep(msg) -> None:
            self.received[topic][stamp_of(msg)] = msg
        return keep

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == 'tracker_head':
                self.diagnostics.append({'_message': status.message,
                                         **{v.key: v.value for v in status.values}})

    def until(self, condition, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if self.process.poll() is not None:
                raise RuntimeError(f'tracker_head exited: {self.process.stdout.read()}')
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what} did not happen within {timeout_s:g} s')
            self.executor.spin_once(timeout_sec=0.02)

    def holds_for(self, condition, duration_s: float) -> bool:
        """Whether ``condition`` stays true while spinning for ``duration_s``."""
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            if not condition():
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def trigger(self, k: int) -> None:
        msg = TimeReference(source='fpga_trigger')
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns(k), 1_000_000_000)
        msg.time_ref = msg.header.stamp
        self.trigger_pub.publish(msg)

    def head_sample(self, k: int) -> JointState:
        """Trigger ``k`` and wait for the head's joint states of it.

        The first trigger is sent again until the head answers: the test's publisher may see
        the head's subscription matched before the head has matched the publisher, and a
        volatile reader loses what was written before its own match (CI: trigger 0 lost once).
        A repeat that does arrive is skipped by the head (``triggers_out_of_order``).
        """
        joints = self.received['/tracker/head/joint_states']
        first = not joints
        self.trigger(k)
        for _ in range(4 if first else 0):
            with contextlib.suppress(TimeoutError):
                self.until(lambda: t_ns(k) in joints, 2.0, f'joint states of trigger {k}')
                break
            self.trigger(k)
        self.until(lambda: t_ns(k) in joints, 10.0, f'joint states of trigger {k}')
        return joints[t_ns(k)]

    def centroid(self, k: int, spot_m: tuple[float, float]) -> str:
        """Send the centroid of trigger ``k``; return the status the head reports for it."""
        msg = PointStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns(k), 1_000_000_000)
        msg.header.frame_id = 'psd'
        msg.point.x, msg.point.y, msg.point.z = spot_m[0], spot_m[1], 0.5
        self.centroid_pub.publish(msg)
        statuses = self.received['/tracker/status']
        self.until(lambda: t_ns(k) in statuses, 10.0, f'status of trigger {k}')
        return statuses[t_ns(k)].status[0].message

    def sample(self, k: int, blocked: bool = False) -> str:
        self.head_sample(k)
        return self.centroid(k, (math.nan, math.nan) if blocked else (0.0, 0.0))

    def command(self, k: int, voltages_v: tuple[float, float]) -> None:
        msg = JointState(name=['azimuth', 'elevation'], effort=list(voltages_v))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns(k), 1_000_000_000)
        self.command_pub.publish(msg)

    def value(self, k: int, key: str) -> str:
        status = self.received['/tracker/status'][t_ns(k)].status[0]
        return {v.key: v.value for v in status.values}[key]

    def close(self) -> str:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            output, _ = self.process.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            output, _ = self.process.communicate()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.lease.release()
        return output


@pytest.fixture
def head_process():
    started = []

    def start(*params: str) -> Head:
        started.append(Head(*params))
        return started[-1]
    yield start
    for head in started:
        head.close()


def test_status_per_sample_and_recovery_of_the_ifm_set_by_adm(head_process):
    # Beam broken for triggers 10–14; the ADM needs 4.5 ms after it returns at trigger 15, so
    # the first valid distance is at trigger 20 (τ = 0.020 s ≥ 0.015 + 0.0045).
    head = head_process('distance.mode:=ifm_set_by_adm', 'distance.adm_acquisition_time_s:=0.0045')
    statuses = [head.sample(k, blocked=10 <= k < 15) for k in range(25)]
    expected = ['ALL_OK'] * 10 + ['NO_TARGET'] * 5 + ['NO_DISTANCE'] * 5 + ['ALL_OK'] * 5
    assert statuses == expected
    states = [head.value(k, 'tracker_state') for k in range(25)]
    assert states == ['READY'] * 10 + ['NOT_READY'] * 5 + ['BUSY'] * 5 + ['READY'] * 5
    assert [head.value(k, 'distance_phase') for k in (9, 12, 17, 22)] == \
        ['VALID', 'LOST', 'ACQUIRING', 'VALID']
    good = {t_ns(k) for k, s in enumerate(statuses) if s == 'ALL_OK'}
    spherical = head.received['/tracker/spherical']
    head.until(lambda: set(spherical) >= good, 5.0, 'the good samples on /tracker/spherical')
    assert set(spherical) == good
    for msg in spherical.values():
        assert msg.name == ['distance', 'azimuth', 'elevation']
        assert np.all(np.isfinite(msg.position))
    levels = {head.received['/tracker/status'][t_ns(k)].status[0].level for k in (0, 12, 17)}
    assert levels == {b'\x00', b'\x02'}
    head.until(lambda: any(d.get('beam_breaks') == '1' and d.get('samples_all_ok') == '15'
                           for d in head.diagnostics), 5.0, 'the counts on /diagnostics')


def test_ifm_only_reports_no_distance_after_a_break_until_homed(head_process):
    head = head_process('distance.mode:=ifm', 'distance.homing_time_s:=0.0045')
    statuses = [head.sample(k, blocked=5 <= k < 8) for k in range(13)]
    assert statuses == ['ALL_OK'] * 5 + ['NO_TARGET'] * 3 + ['NO_DISTANCE'] * 5
    assert head.value(12, 'tracker_state') == 'NOT_READY'
    assert head.home.wait_for_service(timeout_sec=10.0)
    future = head.home.call_async(Trigger.Request())
    head.until(future.done, 10.0, 'the homing service to answer')
    assert future.result().success
    # Homing from τ = 0.012 s (the last trigger) for 4.5 ms: valid from trigger 17 on.
    statuses = [head.sample(k) for k in range(13, 20)]
    assert statuses == ['NO_DISTANCE'] * 4 + ['ALL_OK'] * 3
    assert [head.value(k, 'tracker_state') for k in (13, 16, 17)] == ['BUSY', 'BUSY', 'READY']
    good = {t_ns(k) for k in (0, 1, 2, 3, 4, 17, 18, 19)}
    spherical = head.received['/tracker/spherical']
    head.until(lambda: set(spherical) >= good, 5.0, 'the good samples on /tracker/spherical')
    assert set(spherical) == good


def test_lockstep_head_waits_for_the_command_of_the_previous_trigger(head_process):
    head = head_process('pointing_mode:=closed_loop', 'wait_for_command:=true',
                        'command_timeout_s:=0.5')
    at_rest = head.head_sample(0)
    assert list(at_rest.velocity) == [0.0, 0.0]
    head.trigger(1)
    joints = head.received['/tracker/head/joint_states']
    assert head.holds_for(lambda: t_ns(1) not in joints, 0.3)
    head.command(0, (2.0, -1.0))
    head.until(lambda: t_ns(1) in joints, 10.0, 'trigger 1 after its command')
    # The command of trigger 0 drove both axes from rest over [t_0, t_1] (the DC-motor block).
    expected = [motor.step(np.zeros(3), u, 1e-3, params)
                for u, params in zip((2.0, -1.0), axis_motor_params(TrackerHeadParams()),
                                     strict=True)]
    np.testing.assert_allclose(joints[t_ns(1)].velocity, [x[1] for x in expected], rtol=1e-9)
    np.testing.assert_allclose(joints[t_ns(1)].effort, [x[0] for x in expected], rtol=1e-9)
    # No command for trigger 1: trigger 2 goes on after the timeout with the latest command.
    started = time.monotonic()
    head.trigger(2)
    head.until(lambda: t_ns(2) in joints, 10.0, 'trigger 2 after the command timeout')
    assert time.monotonic() - started >= 0.45
    assert joints[t_ns(2)].velocity[0] > joints[t_ns(1)].velocity[0] > 0.0
    head.until(lambda: any(d.get('late_commands') == '1' for d in head.diagnostics), 5.0,
               'late_commands on /diagnostics')


def test_realtime_head_moves_with_the_latest_command_it_has(head_process):
    head = head_process('pointing_mode:=closed_loop')
    head.head_sample(0)
    # No command yet: the head does not wait, it holds zero volts.
    assert list(head.head_sample(1).velocity) == [0.0, 0.0]
    head.command(0, (2.0, 0.0))
    k = 2
    while head.head_sample(k).velocity[0] == 0.0:
        k += 1
        assert k < 100, 'the command never reached the head'
    assert head.received['/tracker/head/joint_states'][t_ns(k)].velocity[1] == 0.0


def test_realtime_head_warns_when_the_commands_keep_coming_late(head_process):
    """Realtime with a command latency of 2 periods and no controller: every command is late;
    after a full window of 1000 triggers the head says the graph is not keeping up, once, in
    its log and as an alarm on /diagnostics."""
    head = head_process('pointing_mode:=closed_loop', 'command_latency_triggers:=2')
    for k in range(1100):
        head.head_sample(k) if k in (0, 1099) else head.trigger(k)
    head.until(lambda: any('not keeping up' in d['_message'] for d in head.diagnostics), 5.0,
               'the late-command alarm on /diagnostics')
    output = head.close()
    assert output.count('the graph is not keeping up with this trigger rate') == 1, output[-2000:]
