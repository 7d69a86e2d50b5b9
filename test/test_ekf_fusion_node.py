"""``ekf_fusion`` as a real process, fed over topics from the test: estimates against ground truth,
one per trigger also through a loss of lock, the same numbers as the offline stage, and bad input
counted on /diagnostics.

The measurements and the truth come from the offline runner (rig.yaml defaults). The test plays
the rig in lockstep: trigger k, then the samples released at k, then it waits for /fusion/odom
stamped t_k before trigger k+1. Between 0.20 s and 0.26 s the beam is 'lost': no tracker points,
a NO_TARGET /tracker/status instead.
"""

import importlib.metadata
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import Imu, JointState, TimeReference

from trackerpose_ros.config import default_config_path, load_rig_config
from trackerpose_ros.core.compensation import CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.robot_motion import motion_sample
from trackerpose_ros.nodes.convert import imu_msg, joint_state, point_stamped, time_msg
from trackerpose_ros.orchestrator import child_environment
from trackerpose_ros.sim.fusion_stage import FusionFrontEnd, FusionStage
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params

PLUGIN = 'trackerpose_ros.testing.plugin'
REGISTERED = any(ep.value == PLUGIN for ep in importlib.metadata.entry_points(group='pytest11'))
pytest_plugins = [] if REGISTERED else [PLUGIN]
pytestmark = pytest.mark.integration

DURATION_S = 0.4
LOST_S = (0.20, 0.26)
JOINTS = tuple(f'joint_{i}' for i in range(1, 7))
NAN = float('nan')


class Capture:
    """Every sample the runner delivers, with the trigger it arrives at."""

    def __init__(self) -> None:
        self.events: list[tuple[int, str, float, object]] = []

    def on_sample(self, topic, stamp_s, value, k) -> None:
        if topic in ('/imu/data', '/joint_states'):
            self.events.append((k, topic, stamp_s, value))


@pytest.fixture(scope='module')
def flight():
    """Per trigger: the samples to publish; the truth; the offline stage's estimates."""
    params = rig_params(load_rig_config(default_config_path()))
    recording, capture = Recording(), Capture()
    compensator = CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording)
    rig = Rig(params, stages=[compensator, capture])
    rig.run(DURATION_S, recording=recording)
    clock = rig.clock
    n = round(DURATION_S * params.scenario.timing.trigger_rate_hz)
    per_trigger: list[list[tuple[str, int, object]]] = [[] for _ in range(n)]
    for k, topic, stamp_s, value in capture.events:
        per_trigger[k].append((topic, round(stamp_s * 1e9), value))
    lost = range(round(LOST_S[0] * 1000), round(LOST_S[1] * 1000))
    for stamp_s, point in zip(*recording.signals['/tracker/point'], strict=True):
        k = clock.index_of(round(stamp_s * 1e9))
        per_trigger[k].append(('/tracker/status', clock.stamp_ns(k), None) if k in lost
                              else ('/tracker/point', clock.stamp_ns(k), point))
    # The offline stage on the same stream (in the runner a lost point is just missing).
    offline = Recording()
    stage = FusionStage(FusionFrontEnd(EkfParams(), params.scenario.robot,
                                       params.scenario.timing), offline)
    for k, samples in enumerate(per_trigger):
        for topic, stamp, value in samples:
            if topic != '/tracker/status':
                stage.on_sample(topic, stamp * 1e-9, value, k)
    stage.flush()
    stamps = [clock.stamp_ns(k) for k in range(n)]
    truth = [motion_sample(params.scenario.robot, params.scenario.trajectory,
                           clock.scenario_time_s(k)) for k in range(n)]
    return per_trigger, stamps, truth, offline


@pytest.fixture
def node(ros_domain):
    """The ekf_fusion process; stopped (SIGINT, then SIGKILL) afterwards."""
    proc = subprocess.Popen([sys.executable, '-m', 'trackerpose_ros.nodes.ekf_fusion'],
                            env=child_environment(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    yield proc
    proc.send_signal(signal.SIGINT)
    try:
        proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


def message(topic, stamp, value):
    if topic == '/imu/data':
        return imu_msg(stamp, value[0], value[1], np.eye(3), np.eye(3))
    if topic == '/joint_states':
        return joint_state(JOINTS, stamp, position=value)
    if topic == '/tracker/point':
        return point_stamped(value, stamp, 'tracker')
    return no_target(stamp)


def no_target(stamp):
    """A /tracker/status sample as tracker_head sends it: NO_TARGET (code 3)."""
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.ERROR, name='tracker_head: sample', message='NO_TARGET',
        hardware_id='laser_tracker', values=[KeyValue(key='status_code', value='3')])])
    msg.header.stamp = time_msg(stamp)
    return msg


def wait_matched(publish, ros_session, node, timeout_s=30.0):
    """Until the node subscribes to every input and we see its outputs."""
    for topic, cls in (('/rig/trigger', TimeReference), ('/imu/data', Imu),
                       ('/joint_states', JointState), ('/tracker/point', PointStamped),
                       ('/tracker/status', DiagnosticArray)):
        publish.wait_for_subscribers(topic, cls, timeout_s=timeout_s)
    deadline = time.monotonic() + timeout_s
    while any(ros_session.call(ros_session.node.count_publishers, t) == 0
              for t in ('/fusion/odom', '/diagnostics')):
        assert node.poll() is None, node.communicate()[0]
        assert time.monotonic() < deadline, 'ekf_fusion publishers not seen'
        time.sleep(0.02)


def status_values(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for s in msg.status if s.name.endswith('ekf_fusion')
            for kv in s.values}


def ekf_status(msg: DiagnosticArray) -> DiagnosticStatus:
    return next(s for s in msg.status if s.name.endswith('ekf_fusion'))


def play(publish, probe, per_trigger, stamps, triggers) -> None:
    """Play ``triggers`` in lockstep: trigger k, its samples (the tracker's last), then wait for
    the estimate of ``t_k``."""
    def received(imu: str, encoders: str) -> bool:
        values = status_values(probe.latest('/diagnostics')) if probe.count('/diagnostics') \
            else {}
        return (values.get('imu.received'), values.get('encoders.received')) == (imu, encoders)
    for k in triggers:
        trigger = TimeReference(time_ref=time_msg(stamps[k]), source='fpga_trigger')
        publish('/rig/trigger', trigger, stamp=stamps[k])
        for topic, stamp, value in sorted(per_trigger[k],
                                          key=lambda s: s[0] == '/tracker/point'):
            if k == 0 and topic == '/tracker/point':
                # Across topics arrival order is free: let the start see IMU and encoders first,
                # as the offline stage does, so that both start at t_0.
                probe.wait_until(lambda: received('1', '1'), timeout_s=10.0,
                                 what='first IMU and encoder samples received')
            publish(topic, message(topic, stamp, value), stamp=None)
        probe.wait_for('/fusion/odom', k + 1, timeout_s=10.0)


def next_diagnostics(probe) -> DiagnosticArray:
    """The first /diagnostics message published from now on (what was in flight has come)."""
    time.sleep(0.1)
    seen = probe.count('/diagnostics')
    return probe.wait_for('/diagnostics', seen + 1, timeout_s=5.0)[seen]


def test_node_fuses_topics_to_truth_at_every_trigger_and_counts_bad_input(
        flight, node, ros_session, probe, publish):
    per_trigger, stamps, truth, offline = flight
    probe.subscribe('/fusion/odom', reliable=True)
    probe.subscribe('/diagnostics', reliable=True)
    wait_matched(publish, ros_session, node)

    play(publish, probe, per_trigger, stamps, range(len(stamps)))
    outputs = probe.messages('/fusion/odom')
    got = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in outputs]
    assert got == stamps  # exactly one estimate per trigger, in order, through the lost beam

    # Against the truth (trigger instants after 0.1 s of convergence).
    position = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                          m.pose.pose.position.z] for m in outputs])
    velocity = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y,
                          m.twist.twist.linear.z] for m in outputs])
    p_true = np.array([t.p_smr_m for t in truth])
    v_true = np.array([t.v_smr_mps for t in truth])
    error = np.linalg.norm(position - p_true, axis=1)
    k = np.arange(len(stamps))
    locked = (k >= 100) & ((k < 200) | (k >= 300))
    assert np.sqrt(np.mean(error[locked] ** 2)) < 30e-6
    assert error[(k >= 200) & (k < 260)].max() < 1e-3  # coasting on IMU + encoders
    points = np.array([v for s in per_trigger for t, _, v in s if t == '/tracker/point'])
    differentiated = np.diff(points[100:200], axis=0) * 1000.0
    rms_diff = np.sqrt(np.mean(np.sum((differentiated - v_true[101:200]) ** 2, axis=1)))
    rms_vel = np.sqrt(np.mean(np.sum((velocity - v_true)[locked] ** 2, axis=1)))
    assert rms_vel < rms_diff / 3.0
    msg = outputs[150]
    assert (msg.header.frame_id, msg.child_frame_id) == ('tracker', 'smr')
    pose_cov = np.reshape(msg.pose.covariance, (6, 6))
    assert np.all(np.diag(pose_cov) > 0) and np.all(np.diag(np.reshape(msg.twist.covariance,
                                                                        (6, 6))) > 0)
    # Position error within 4 σ of the published covariance.
    e = position[150] - p_true[150]
    assert e @ np.linalg.solve(pose_cov[:3, :3], e) < 16.0

    # The node over topics gives the offline stage's numbers.
    np.testing.assert_allclose(position, np.array([e.position_m for e in
                                                   offline.values('/fusion/odom')]),
                               rtol=0, atol=1e-9)

    # Bad input: NaN, unknown joints, an off-grid stamp, a duplicate stamp, a status without
    # its code.
    last = stamps[-1]
    publish('/imu/data', imu_msg(last, (NAN, 0.0, 9.8), (0.0, 0.0, 0.0), np.eye(3), np.eye(3)),
            stamp=None)
    publish('/joint_states', joint_state(('shoulder', 'elbow'), last, position=(0.1, 0.2)),
            stamp=None)
    publish('/tracker/point', point_stamped(points[-1], last + 123, 'tracker'), stamp=None)
    imu_last = [(s, v) for samples in per_trigger for t, s, v in samples if t == '/imu/data'][-1]
    publish('/imu/data', message('/imu/data', *imu_last), stamp=None)
    garbled = no_target(last)
    garbled.status[0].values = []
    publish('/tracker/status', garbled, stamp=None)

    def counted() -> bool:
        values = status_values(probe.latest('/diagnostics')) if probe.count('/diagnostics') \
            else {}
        return (values.get('rejected_imu') == '1' and values.get('rejected_joint_states') == '1'
                and values.get('rejected_tracker_point') == '1'
                and values.get('rejected_tracker_status') == '1'
                and values.get('imu.duplicates') == '1')
    probe.wait_until(counted, timeout_s=10.0, what='bad input counted on /diagnostics')
    values = status_values(probe.latest('/diagnostics'))
    assert (values['placeholders'], values['tracker.gate_rejected']) == ('0', '0')
    assert int(values['outputs']) == len(stamps)
    assert values['tracker.empty'] == '60'  # the lost beam
    assert node.poll() is None


def test_diagnostics_are_current_when_published_warn_while_coasting_and_come_at_the_stop(
        flight, node, ros_session, probe, publish):
    """/diagnostics carries the node's values as of its publication (they used to be refreshed
    by a timer of their own just after it: a second stale, the run's last ones never sent);
    no tracker point for longer than the tracker timeout is 'timed out: tracker (coasting)',
    whatever NO_TARGET statuses arrive (they used to keep it 'fusing', silent_s 0.001); the
    values of the stop are published at the stop."""
    per_trigger, stamps, _, _ = flight
    probe.subscribe('/fusion/odom', reliable=True)
    probe.subscribe('/diagnostics', reliable=True)
    wait_matched(publish, ros_session, node)
    timeout_s = EkfParams().tracker_timeout_s
    lost = range(round(LOST_S[0] * 1000), round(LOST_S[1] * 1000))
    assert (lost.stop - lost.start) / 1000 > timeout_s
    # The beam lost since trigger 200 (statuses, no points), to its last lost trigger.
    play(publish, probe, per_trigger, stamps, range(lost.stop))
    msg = next_diagnostics(probe)
    status, values = ekf_status(msg), status_values(msg)
    assert (status.level, status.message) == (DiagnosticStatus.WARN,
                                              'timed out: tracker (coasting)')
    # Every estimate published so far is counted, the newest one named.
    assert (values['outputs'], values['published_stamp_ns']) == (str(lost.stop),
                                                                str(stamps[lost.stop - 1]))
    # Since the last point (trigger 199), not since the last status.
    assert float(values['tracker.silent_s']) == pytest.approx(
        (stamps[lost.stop - 1] - stamps[lost.start - 1]) * 1e-9, abs=1e-6)
    assert int(values['tracker.empty']) == len(lost)

    # Points again: fusing, as of the last trigger.
    play(publish, probe, per_trigger, stamps, range(lost.stop, len(stamps)))
    msg = next_diagnostics(probe)
    status, values = ekf_status(msg), status_values(msg)
    assert (status.level, status.message) == (DiagnosticStatus.OK, 'fusing')
    assert (values['outputs'], values['published_stamp_ns']) == (str(len(stamps)),
                                                                str(stamps[-1]))
    assert values['tracker.silent_s'] == '0.000'
    assert 'rejected_imu' not in values

    # Bad input just after a periodic publication (the next is a wall second away), then the
    # stop: the final values are published on the way out.
    seen = probe.count('/diagnostics')
    probe.wait_for('/diagnostics', seen + 1, timeout_s=5.0)
    publish('/imu/data', imu_msg(stamps[-1], (NAN, 0.0, 9.8), (0.0, 0.0, 0.0), np.eye(3),
                                 np.eye(3)), stamp=None)
    time.sleep(0.1)
    node.send_signal(signal.SIGINT)
    node.communicate(timeout=10)
    assert node.returncode == 0
    probe.wait_until(lambda: status_values(probe.latest('/diagnostics')).get('rejected_imu')
                     == '1', timeout_s=5.0, what='the final values on /diagnostics')


def test_a_calibration_file_that_does_not_load_stops_the_node_naming_the_parameter(ros_domain,
                                                                                  tmp_path):
    """``calibration_file`` is read at start-up: a file that does not load ends the node with
    exit code 2 and the parameter's name, before it publishes anything."""
    bad = tmp_path / 'cal.yaml'
    bad.write_text('sphere: {offset_m: 1.0}\n')  # 1 m: outside the offset's range
    result = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.nodes.ekf_fusion', '--ros-args', '-p',
         f'calibration_file:={bad}'], env=child_environment(), capture_output=True, text=True,
        timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f'parameter calibration_file: {bad}' in result.stdout + result.stderr
