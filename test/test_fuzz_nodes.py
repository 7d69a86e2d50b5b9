"""Every subscribing node as a real process, fed bad input over real topics (issue 8).

One ROS domain and one start-up for the whole module: each node runs in its own process with its
topics remapped under ``/fz/NODE/…`` (``/diagnostics`` stays shared), so the nodes do not feed
each other and every message a node gets is one this test sent. ``robot_motion``,
``imu_publisher``, ``encoder_publisher`` and ``environment_sensors`` share ``/rig/trigger`` and
``/clock``; ``tracker_head`` and ``ekf_fusion`` have their own trigger topic.

Per node: good input, the bad kinds (NaN/Inf, wrong ``frame_id``, unknown or missing joint names,
arrays of mismatched lengths, ADC images of wrong encoding/shape/step/size, stamps off the trigger
grid, duplicated, in the past), a flood at ≥ 10× the node's rate, then good input again. Asserted:
the process is alive; each bad message is counted on ``/diagnostics`` with the exact count; the
output after the bad input is the independently expected one; no output a consumer trusts holds
NaN (``/psd/centroid`` NaN is the contract's "no lock", allowed only with a signal below the lock
threshold).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import (
    FluidPressure,
    Illuminance,
    Image,
    Imu,
    JointState,
    RelativeHumidity,
    Temperature,
    TimeReference,
)

from trackerpose_ros.config import default_config_path, load_rig_config
from trackerpose_ros.core.robot_motion import motion_sample
from trackerpose_ros.middleware import DDS_PROFILE_VARIABLES, dds_profile_path
from trackerpose_ros.nodes.convert import (
    adc_image,
    imu_msg,
    joint_state,
    odometry,
    point_stamped,
    time_msg,
)
from trackerpose_ros.orchestrator import RosSession, child_environment
from trackerpose_ros.sim.rig import rig_params
from trackerpose_ros.testing.domain import DomainLease
from trackerpose_ros.testing.inject import Injector
from trackerpose_ros.testing.probe import Probe, stamp_ns

pytestmark = pytest.mark.integration

T0_NS = 1_000_000_000  # rig.yaml start_time_s
PERIOD_NS = 1_000_000  # rig.yaml trigger_rate_hz 1000
NAN, INF = float('nan'), float('inf')
AXES = ('azimuth', 'elevation')
SPHERICAL = ('distance', 'azimuth', 'elevation')
JOINTS = tuple(f'joint_{i}' for i in range(1, 7))
ENV = {'/env/temperature': Temperature, '/env/pressure': FluidPressure,
       '/env/humidity': RelativeHumidity, '/env/illuminance': Illuminance}
# Node → (its remapped topics and their types). /rig/trigger remapped only where listed.
REMAPPED = {
    'fpga_centroid': {'/psd/adc': Image, '/psd/centroid': PointStamped},
    'mirror_controller': {'/psd/centroid': PointStamped, '/tracker/head/joint_states': JointState,
                          '/tracker/spherical': JointState, '/fusion/odom': Odometry,
                          '/tracker/head/command': JointState},
    'tracker_head': {'/rig/trigger': TimeReference, '/tracker/head/command': JointState,
                     '/psd/centroid': PointStamped, '/tracker/head/joint_states': JointState,
                     '/rig/truth/head': JointState, '/tracker/spherical': JointState,
                     '/tracker/status': DiagnosticArray},
    'environment_compensator': {'/tracker/spherical': JointState, **ENV,
                                '/tracker/point': PointStamped},
    'ekf_fusion': {'/rig/trigger': TimeReference, '/tracker/point': PointStamped,
                   '/tracker/status': DiagnosticArray, '/imu/data': Imu,
                   '/joint_states': JointState, '/fusion/odom': Odometry},
    'psd_adc_emulator': {'/rig/truth/head': JointState, '/psd/adc': Image},
    'robot_motion': {'/rig/truth/odom': Odometry},
    'imu_publisher': {'/imu/data': Imu},
    'encoder_publisher': {'/joint_states': JointState},
    'environment_sensors': dict(ENV),
}
# What each node publishes (the rest of its topics are its inputs).
OUTPUTS = {
    'fpga_centroid': ('/psd/centroid',),
    'mirror_controller': ('/tracker/head/command',),
    'tracker_head': ('/tracker/head/joint_states', '/tracker/spherical', '/tracker/status',
                     '/rig/truth/head'),
    'environment_compensator': ('/tracker/point',),
    'ekf_fusion': ('/fusion/odom',),
    'psd_adc_emulator': ('/psd/adc',),
    'robot_motion': ('/rig/truth/odom',),
    'imu_publisher': ('/imu/data',),
    'encoder_publisher': ('/joint_states',),
    'environment_sensors': tuple(ENV),
}


def fz(node: str, topic: str) -> str:
    return f'/fz/{node}{topic}'


def t_ns(k: int) -> int:
    return T0_NS + k * PERIOD_NS


class Fleet:
    """The node processes, this test's ROS session, probe and publisher."""

    def __init__(self, log_dir: Path) -> None:
        self.session = RosSession('trackerpose_fuzz', use_sim_time=True)
        self.probe = Probe(self.session, timeout_s=20.0)
        self.publish = Injector(self.session, timeout_s=30.0)
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.probe.subscribe('/diagnostics', DiagnosticArray, reliable=True)
        for node, topics in REMAPPED.items():
            for topic in OUTPUTS[node]:
                self.probe.subscribe(fz(node, topic), topics[topic], reliable=True, depth=5000)
        config = str(default_config_path())
        for node, topics in REMAPPED.items():
            remaps = [a for topic in topics for a in ('-r', f'{topic}:={fz(node, topic)}')]
            log = open(log_dir / f'{node}.log', 'w')  # noqa: SIM115 (closed in stop)
            self.procs[node] = subprocess.Popen(
                [sys.executable, '-m', f'trackerpose_ros.nodes.{node}', '--ros-args',
                 '--params-file', config, *remaps], env=child_environment(),
                stdout=log, stderr=subprocess.STDOUT)
            log.close()
        self.probe.add_guard(self.check_alive)

    def check_alive(self) -> None:
        dead = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
        if dead:
            logs = '\n'.join(f'--- {n} ---\n' + (self.log_dir / f'{n}.log').read_text()[-3000:]
                             for n in dead)
            raise AssertionError(f'node process(es) died: {dead}\n{logs}')

    def wait_up(self, timeout_s: float = 90.0) -> None:
        """Until every node subscribes to each of its inputs and publishes its outputs."""
        for node, topics in REMAPPED.items():
            for topic, cls in topics.items():
                if topic not in OUTPUTS[node]:
                    self.publish.wait_for_subscribers(fz(node, topic), cls, timeout_s=timeout_s)
        for topic, cls in (('/rig/trigger', TimeReference), ('/clock', Clock)):
            self.publish.wait_for_subscribers(topic, cls, count=4, timeout_s=timeout_s)
        deadline = time.monotonic() + timeout_s
        node = self.session.node
        for name in REMAPPED:
            for topic in OUTPUTS[name]:
                while self.session.call(node.count_publishers, fz(name, topic)) == 0:
                    self.check_alive()
                    assert time.monotonic() < deadline, f'{name} never published {topic}'
                    time.sleep(0.05)

    def send(self, node: str, topic: str, msg) -> None:
        self.publish(fz(node, topic) if topic in REMAPPED[node] else topic, msg, stamp=None)

    def out(self, node: str, topic: str) -> list:
        return self.probe.messages(fz(node, topic))

    def wait_out(self, node: str, topic: str, count: int, timeout_s: float = 20.0) -> list:
        return self.probe.wait_for(fz(node, topic), count, timeout_s)

    def diagnostics(self, node: str) -> dict[str, str]:
        """The latest values (and ``_message``, ``_level``) of ``node``'s status."""
        for msg in reversed(self.probe.messages('/diagnostics')):
            for status in msg.status:
                if status.name == f'/{node}':
                    return {**{kv.key: kv.value for kv in status.values},
                            '_message': status.message, '_level': status.level}
        return {}

    def wait_counts(self, node: str, expected: dict, timeout_s: float = 15.0) -> dict[str, str]:
        """Until ``node`` reports every ``expected`` key with that value (as text)."""
        want = {k: v if isinstance(v, bytes) else str(v) for k, v in expected.items()}

        def value(got: dict, key: str) -> str | bytes | None:
            # A counter that never counted is not reported: it stands for 0.
            zero = '0' if isinstance(want[key], str) and want[key].isdigit() else None
            return got.get(key, zero)

        def reached() -> bool:
            got = self.diagnostics(node)
            return all(value(got, k) == v for k, v in want.items())
        try:
            self.probe.wait_until(reached, timeout_s, f'{node} counts {want}')
        except TimeoutError:
            got = self.diagnostics(node)
            raise AssertionError(f'{node}: expected {want}, reported '
                                 f'{ {k: value(got, k) for k in want} } (all: {got})') from None
        return self.diagnostics(node)

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.session.close()


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    lease = DomainLease(range(100, 201))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        if not any(os.environ.get(v) for v in DDS_PROFILE_VARIABLES):
            mp.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(dds_profile_path()))
        fleet = Fleet(tmp_path_factory.mktemp('fuzz_logs'))
        try:
            fleet.wait_up()
            yield fleet
            fleet.check_alive()
        finally:
            fleet.stop()
            lease.release()


def flood(fleet: Fleet, node: str, topic: str, messages: list, rate_hz: float) -> None:
    """Publish ``messages`` paced at ``rate_hz`` (in bursts of 10)."""
    start = time.perf_counter()
    for i, msg in enumerate(messages):
        if i % 10 == 0:
            delay = start + i / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        fleet.send(node, topic, msg)


def joints_msg(names, stamp, position=(), velocity=(), effort=(), frame_id=''):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp, msg.header.frame_id = time_msg(stamp), frame_id
    return msg


def no_nan_or_no_lock(points: list, threshold: float) -> None:
    for m in points:
        assert math.isfinite(m.point.z)
        if math.isnan(m.point.x) or math.isnan(m.point.y):
            assert math.isnan(m.point.x) and math.isnan(m.point.y) and m.point.z < threshold
        assert not (math.isinf(m.point.x) or math.isinf(m.point.y))


def finite_point(m) -> bool:
    return all(math.isfinite(v) for v in (m.point.x, m.point.y, m.point.z))


# -- fpga_centroid: /psd/adc -------------------------------------------------------------------
def centroid_of(block, offsets, gains, l_eff=0.020):
    """CONTRACT.md's formula, written out independently of the node."""
    x1, x2, y1, y2 = (block.mean(axis=1) - offsets) * gains
    s = x1 + x2 + y1 + y2
    return (l_eff / 2 * ((x2 + y1) - (x1 + y2)) / s, l_eff / 2 * ((x2 + y2) - (x1 + y1)) / s,
            s / (4 * 4095))


def test_fpga_centroid_rejects_malformed_adc_images_and_keeps_converting(fleet):
    section = yaml.safe_load(default_config_path().read_text())['fpga_centroid']
    offsets = np.array(section['ros__parameters']['channel_offsets'])
    gains = np.array(section['ros__parameters']['channel_gains'])
    rng = np.random.default_rng(8)
    good = {k: rng.integers(600, 1400, (4, 16)).astype(np.uint16) for k in range(5)}
    for k, block in good.items():
        fleet.send('fpga_centroid', '/psd/adc', adc_image(block, t_ns(k)))
    fleet.wait_out('fpga_centroid', '/psd/centroid', 5)

    def bad(**change) -> Image:
        msg = adc_image(good[0], t_ns(5))
        for key, value in change.items():
            setattr(msg, key, value)
        return msg
    data = bytes(adc_image(good[0], 0).data)
    malformed = [bad(encoding='mono16'), bad(encoding='16SC1'), bad(height=3),
                 bad(height=5), bad(width=0, step=0, data=b''), bad(step=30),
                 bad(data=data[:-2]), bad(data=data + b'\0\0'), bad(width=17)]
    wrong_frame = adc_image(good[1], t_ns(5), frame_id='camera')
    for msg in [*malformed, wrong_frame]:
        fleet.send('fpga_centroid', '/psd/adc', msg)
    # Big-endian is a valid encoding of the same codes; a duplicate and an old stamp convert.
    big = adc_image(good[2], t_ns(6))
    big.is_bigendian, big.data = 1, good[2].astype('>u2').tobytes()
    fleet.send('fpga_centroid', '/psd/adc', big)
    fleet.send('fpga_centroid', '/psd/adc', adc_image(good[3], t_ns(6)))  # duplicate stamp
    fleet.send('fpga_centroid', '/psd/adc', adc_image(good[4], t_ns(2)))  # in the past
    dark = np.full((4, 16), 60, np.uint16)  # ambient only: z ≈ 0.015, below the threshold
    fleet.send('fpga_centroid', '/psd/adc', adc_image(dark, t_ns(7)))
    counts = fleet.wait_counts('fpga_centroid', {
        'rejected_adc_block': len(malformed) + 1, 'duplicate_blocks': 1,
        'out_of_order_blocks': 1, 'blocks': 9})
    assert counts['unlocked_blocks'] == '1'
    # A flood at 10 kHz (10× the trigger rate), then good blocks again.
    flood_blocks = [adc_image(good[k % 5], t_ns(100 + k)) for k in range(2000)]
    flood(fleet, 'fpga_centroid', '/psd/adc', flood_blocks, 10_000.0)
    after = {3000 + k: rng.integers(600, 1400, (4, 16)).astype(np.uint16) for k in range(5)}
    for k, block in after.items():
        fleet.send('fpga_centroid', '/psd/adc', adc_image(block, t_ns(k)))
    fleet.probe.wait_until(
        lambda: {t_ns(k) for k in after} <= {stamp_ns(m) for m in
                                             fleet.out('fpga_centroid', '/psd/centroid')},
        20.0, 'centroids of the blocks after the flood')
    points = fleet.out('fpga_centroid', '/psd/centroid')
    assert all(m.header.frame_id == 'psd' for m in points)
    no_nan_or_no_lock(points, 0.05)
    by_stamp = {stamp_ns(m): m for m in points}
    for k, block in {**good, **after}.items():
        expected = centroid_of(block, offsets, gains)
        got = by_stamp[t_ns(k)].point if k in after else points[k].point
        np.testing.assert_allclose((got.x, got.y, got.z), expected, rtol=1e-9, atol=1e-12)
    big_out = points[5].point
    np.testing.assert_allclose((big_out.x, big_out.y, big_out.z),
                               centroid_of(good[2], offsets, gains), rtol=1e-9, atol=1e-12)
    # Every flooded block arrived or was dropped by the transport; none came out twice.
    flood_out = [stamp_ns(m) for m in points if t_ns(100) <= stamp_ns(m) < t_ns(2100)]
    assert len(flood_out) == len(set(flood_out)) and len(flood_out) > 0


# -- mirror_controller: /psd/centroid, /tracker/head/joint_states, /tracker/spherical, /fusion/odom
def test_mirror_controller_sends_one_finite_command_per_centroid_whatever_it_gets(fleet):
    node = 'mirror_controller'

    def centroid(k, x=1e-5, y=-2e-5, z=0.5, frame='psd'):
        return point_stamped((x, y, z), t_ns(k), frame)

    def encoders(k, az=0.3, el=0.1):
        return joint_state(AXES, t_ns(k), position=(az, el), velocity=(0.0, 0.0))
    fleet.send(node, '/tracker/spherical', joint_state(SPHERICAL, t_ns(0),
                                                       position=(5.0, 0.3, 0.1)))
    for k in range(5):
        fleet.send(node, '/tracker/head/joint_states', encoders(k))
        fleet.send(node, '/psd/centroid', centroid(k))
    fleet.wait_out(node, '/tracker/head/command', 5)
    # Bad inputs that are not centroids: counted, no command.
    bad_inputs = {
        '/tracker/head/joint_states': [
            encoders(5, az=NAN), encoders(5, el=INF),
            joints_msg(('pan', 'tilt'), t_ns(5), position=(0.1, 0.2)),
            joints_msg(AXES, t_ns(5), position=(0.3,)),
            joints_msg(('azimuth',), t_ns(5), position=(0.3,))],
        '/tracker/spherical': [
            joint_state(SPHERICAL, t_ns(5), position=(NAN, 0.3, 0.1)),
            joints_msg(('distance', 'azimuth'), t_ns(5), position=(5.0, 0.3, 0.1)),
            joints_msg(('range', 'azimuth', 'elevation'), t_ns(5), position=(5.0, 0.3, 0.1))],
        '/fusion/odom': [odometry(t_ns(5), (NAN, 0.0, 1.0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 0)),
                         odometry(t_ns(5), (1.0, 0.0, 1.0), (0, 0, 0, 1), (INF, 0, 0),
                                  (0, 0, 0))],
    }
    for topic, messages in bad_inputs.items():
        for msg in messages:
            fleet.send(node, topic, msg)
    fleet.send(node, '/tracker/head/joint_states', encoders(5))
    fleet.send(node, '/tracker/head/joint_states', encoders(6))
    # Bad centroids: each still gets its command (the last voltages), counted.
    bad_centroids = [centroid(5, x=INF), centroid(5, frame='tracker'), centroid(4),  # duplicate
                     centroid(2)]  # in the past
    for msg in bad_centroids:
        fleet.send(node, '/psd/centroid', msg)
    fleet.send(node, '/psd/centroid', centroid(6, x=NAN, y=NAN, z=0.01))  # no lock: not bad
    fleet.wait_out(node, '/tracker/head/command', 10)
    counts = fleet.wait_counts(node, {
        'rejected_joint_states': 5, 'rejected_spherical': 3, 'rejected_odom': 2,
        'rejected_centroid': 4, 'commands': 10})
    assert counts['lock_state'] in ('HOLDING', 'REACQUIRING', 'LOST'), counts
    # A flood of centroids at 10 kHz with their encoder samples, then normal input.
    for k in range(7, 1007):
        fleet.send(node, '/tracker/head/joint_states', encoders(k))
    flood(fleet, node, '/psd/centroid', [centroid(k) for k in range(7, 1007)], 10_000.0)
    for k in range(1007, 1012):
        fleet.send(node, '/tracker/head/joint_states', encoders(k))
        fleet.send(node, '/psd/centroid', centroid(k))
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(1011) for m in fleet.out(node, '/tracker/head/command')),
        20.0, 'the command of the last centroid')
    commands = fleet.out(node, '/tracker/head/command')
    for m in commands:
        assert list(m.name) == list(AXES) and len(m.effort) == 2
        assert all(math.isfinite(v) for v in m.effort), m
    stamps = [stamp_ns(m) for m in commands]
    # One command per centroid, with its stamp, in order of arrival.
    assert stamps[:10] == [t_ns(k) for k in (0, 1, 2, 3, 4, 5, 5, 4, 2, 6)]
    fleet.wait_counts(node, {'commands': len(commands)})


# -- tracker_head: /rig/trigger (own), /tracker/head/command, /psd/centroid ----------------------
def test_tracker_head_rejects_bad_commands_centroids_and_triggers(fleet):
    node = 'tracker_head'

    def trigger(stamp):
        msg = TimeReference(time_ref=time_msg(stamp), source='fpga_trigger')
        msg.header.stamp = time_msg(stamp)
        return msg

    def command(k, effort=(0.1, -0.1), names=AXES):
        return joints_msg(names, t_ns(k), effort=effort)
    for k in range(5):
        fleet.send(node, '/rig/trigger', trigger(t_ns(k)))
        fleet.send(node, '/tracker/head/command', command(k))
    fleet.wait_out(node, '/tracker/head/joint_states', 5)
    for k in range(5):
        fleet.send(node, '/psd/centroid', point_stamped((1e-5, 1e-5, 0.5), t_ns(k), 'psd'))
    fleet.wait_out(node, '/tracker/status', 5)
    bad_commands = [command(5, (NAN, 0.0)), command(5, (0.0, INF)),
                    command(5, (0.1, 0.1), ('pan', 'tilt')),
                    joints_msg(AXES, t_ns(5), effort=(0.1,)),
                    joints_msg(AXES, t_ns(5), position=(0.0, 0.0))]  # no effort at all
    for msg in bad_commands:
        fleet.send(node, '/tracker/head/command', msg)
    bad_triggers = [t_ns(5) + 123, t_ns(4), t_ns(1), T0_NS - 5 * PERIOD_NS]
    for stamp in bad_triggers:
        fleet.send(node, '/rig/trigger', trigger(stamp))
    bad_centroids = [point_stamped((INF, 0.0, 0.5), t_ns(5), 'psd'),
                     point_stamped((0.0, 0.0, 0.5), t_ns(3), 'psd'),  # already used
                     point_stamped((0.0, 0.0, 0.5), t_ns(900), 'psd')]  # no such sample
    fleet.send(node, '/rig/trigger', trigger(t_ns(5)))
    fleet.wait_out(node, '/tracker/head/joint_states', 6)
    for msg in bad_centroids:
        fleet.send(node, '/psd/centroid', msg)
    fleet.send(node, '/psd/centroid', point_stamped((1e-5, 1e-5, 0.5), t_ns(5), 'psd'))
    # Off the grid and before the start are rejected, the repeated and older ones skipped;
    # the good centroid of t_5 after the Inf one still finds its sample.
    fleet.wait_counts(node, {'rejected_command': 5, 'rejected_trigger': 2,
                             'triggers_out_of_order': 2, 'rejected_centroid': 3,
                             'last_trigger_index': 5, 'samples_all_ok': 6})
    # A flood: 10 000 commands/s with 1000 triggers/s × 10, then normal triggers.
    flood(fleet, node, '/tracker/head/command', [command(6 + i // 10) for i in range(2000)],
          10_000.0)
    for k in range(6, 206):
        fleet.send(node, '/rig/trigger', trigger(t_ns(k)))
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(205)
                    for m in fleet.out(node, '/tracker/head/joint_states')),
        20.0, 'joint states of the last trigger')
    joints = fleet.out(node, '/tracker/head/joint_states')
    stamps = [stamp_ns(m) for m in joints]
    assert stamps == sorted(set(stamps)) and set(stamps) <= {t_ns(k) for k in range(206)}
    for m in joints:
        assert all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)), m
    for m in fleet.out(node, '/tracker/spherical'):
        assert all(math.isfinite(v) for v in m.position)
    # Each trigger the transport dropped in the burst is counted as missed.
    fleet.wait_counts(node, {'triggers_missed': 206 - len(stamps)})


# -- environment_compensator: /tracker/spherical, /env/* -----------------------------------------
def test_environment_compensator_rejects_bad_readings_and_samples_and_never_emits_nan(fleet):
    node = 'environment_compensator'

    def reading(topic, value, stamp, frame='tracker'):
        cls = ENV[topic]
        field = {'/env/temperature': 'temperature', '/env/pressure': 'fluid_pressure',
                 '/env/humidity': 'relative_humidity', '/env/illuminance': 'illuminance'}[topic]
        msg = cls(**{field: value})
        msg.header.stamp, msg.header.frame_id = time_msg(stamp), frame
        return msg
    nominal = {'/env/temperature': 20.0, '/env/pressure': 101_325.0, '/env/humidity': 0.5,
               '/env/illuminance': 100.0}
    for topic, value in nominal.items():
        fleet.send(node, topic, reading(topic, value, t_ns(0)))
    fleet.wait_counts(node, {'temperature_readings': 1, 'pressure_readings': 1,
                             'humidity_readings': 1})
    raw = (8.0, 0.4, -0.2)
    for k in range(5):
        fleet.send(node, '/tracker/spherical', joint_state(SPHERICAL, t_ns(k), position=raw))
    fleet.wait_out(node, '/tracker/point', 5)
    bad_readings = [('/env/temperature', NAN), ('/env/temperature', INF),
                    ('/env/temperature', 400.0), ('/env/pressure', NAN), ('/env/pressure', -1.0),
                    ('/env/humidity', INF), ('/env/humidity', 3.0), ('/env/illuminance', NAN)]
    for topic, value in bad_readings:
        fleet.send(node, topic, reading(topic, value, t_ns(5)))
    bad_samples = [
        joint_state(SPHERICAL, t_ns(5), position=(NAN, 0.4, -0.2)),
        joint_state(SPHERICAL, t_ns(5), position=(8.0, INF, -0.2)),
        joint_state(SPHERICAL, t_ns(5), position=(-8.0, 0.4, -0.2)),
        joint_state(SPHERICAL, t_ns(5), position=(0.0, 0.4, -0.2)),
        joints_msg(('distance', 'azimuth'), t_ns(5), position=(8.0, 0.4)),
        joints_msg(SPHERICAL, t_ns(5), position=(8.0, 0.4)),
        joints_msg(('range', 'pan', 'tilt'), t_ns(5), position=raw)]
    for msg in bad_samples:
        fleet.send(node, '/tracker/spherical', msg)
    fleet.wait_counts(node, {'rejected_temperature': 3, 'rejected_pressure': 2,
                             'rejected_humidity': 2, 'rejected_illuminance': 1,
                             'rejected_spherical': len(bad_samples), 'points': 5})
    # Duplicated and past stamps are still compensated (the point depends on the sample alone).
    for k in (4, 4, 1):
        fleet.send(node, '/tracker/spherical', joint_state(SPHERICAL, t_ns(k), position=raw))
    flood(fleet, node, '/tracker/spherical',
          [joint_state(SPHERICAL, t_ns(10 + k), position=raw) for k in range(2000)], 10_000.0)
    for k in range(3000, 3005):
        fleet.send(node, '/tracker/spherical', joint_state(SPHERICAL, t_ns(k), position=raw))
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(3004) for m in fleet.out(node, '/tracker/point')),
        20.0, 'the point of the last sample')
    points = fleet.out(node, '/tracker/point')
    assert all(finite_point(m) and m.header.frame_id == 'tracker' for m in points)
    # The nominal air was kept (the bad readings were dropped): the factor is n0/n(nominal) = 1.
    d, az, el = raw
    expected = d * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                             math.sin(el)])
    for m in points:
        np.testing.assert_allclose((m.point.x, m.point.y, m.point.z), expected, rtol=0,
                                   atol=1e-6 * d)
    assert [stamp_ns(m) for m in points[5:8]] == [t_ns(4), t_ns(4), t_ns(1)]


# -- ekf_fusion: /rig/trigger (own), /imu/data, /joint_states, /tracker/point, /tracker/status ---
def status_msg(stamp, code: str | None):
    values = [] if code is None else [KeyValue(key='status_code', value=code)]
    msg = DiagnosticArray(status=[DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                                   name='tracker_head: sample',
                                                   message='NO_TARGET', values=values)])
    msg.header.stamp = time_msg(stamp)
    return msg


def test_ekf_fusion_rejects_bad_samples_and_keeps_estimating_the_truth(fleet):
    node = 'ekf_fusion'
    scenario = rig_params(load_rig_config(default_config_path())).scenario
    truth = {k: motion_sample(scenario.robot, scenario.trajectory, k * 1e-3)
             for k in range(4000)}
    dropped: set[str] = set()

    def trigger(k):
        msg = TimeReference(time_ref=time_msg(t_ns(k)), source='fpga_trigger')
        msg.header.stamp = time_msg(t_ns(k))
        return msg

    def imu(k, force=None):
        s = truth[k]
        return imu_msg(t_ns(k), s.specific_force_imu_mps2 if force is None else force,
                       s.angular_rate_imu_radps, np.eye(3) * 1e-4, np.eye(3) * 1e-6)

    def play(k, wait=True):
        fleet.send(node, '/rig/trigger', trigger(k))
        if k % 2 == 0 and 'imu' not in dropped:
            fleet.send(node, '/imu/data', imu(k))
        if k % 4 == 0:
            fleet.send(node, '/joint_states', joint_state(JOINTS, t_ns(k),
                                                          position=truth[k].q_rad))
        if k == 0:
            time.sleep(0.5)  # the filter starts with IMU and encoders at t_0 (arrival order)
        if 'tracker' not in dropped:
            fleet.send(node, '/tracker/point', point_stamped(truth[k].p_smr_m, t_ns(k),
                                                             'tracker'))
        if wait:
            fleet.probe.wait_until(
                lambda: any(stamp_ns(m) == t_ns(k) for m in fleet.out(node, '/fusion/odom')),
                10.0, f'/fusion/odom of trigger {k}')

    for k in range(60):
        play(k)
    # Bad samples at trigger 60 (after its good ones).
    play(60)
    p = truth[60].p_smr_m
    bad = [
        ('/imu/data', imu(60, force=(NAN, 0.0, 9.8))),
        ('/imu/data', imu(60, force=(INF, 0.0, 9.8))),
        ('/imu/data', imu(60)),                                      # duplicate
        ('/imu/data', imu(40)),                                      # in the past
        ('/imu/data', imu_msg(t_ns(60) + 77, (0, 0, 9.8), (0, 0, 0), np.eye(3), np.eye(3))),
        ('/joint_states', joint_state(JOINTS, t_ns(60), position=[NAN] * 6)),
        ('/joint_states', joint_state(('shoulder', 'elbow'), t_ns(60), position=(0.1, 0.2))),
        ('/joint_states', joints_msg(JOINTS, t_ns(60), position=truth[60].q_rad[:5])),
        ('/joint_states', joints_msg(JOINTS[:5], t_ns(60), position=truth[60].q_rad[:5])),
        ('/tracker/point', point_stamped(p, t_ns(60), 'psd')),         # wrong frame
        ('/tracker/point', point_stamped(p, t_ns(60) + 5, 'tracker')),  # off the grid
        ('/tracker/point', point_stamped((NAN, p[1], p[2]), t_ns(60), 'tracker')),
        ('/tracker/status', status_msg(t_ns(60), None)),                # no status code
        ('/tracker/status', status_msg(t_ns(60), 'three')),
    ]
    for topic, msg in bad:
        fleet.send(node, topic, msg)
    counts = fleet.wait_counts(node, {
        'rejected_imu': 3, 'rejected_joint_states': 4, 'rejected_tracker_point': 3,
        'rejected_tracker_status': 2})

    def old_imu() -> int:  # the duplicate and the past sample (set by the node's 1 Hz report)
        got = fleet.diagnostics(node)
        return sum(int(got.get(f'imu.{key}', 0)) for key in ('duplicates', 'out_of_order',
                                                             'too_late'))
    fleet.probe.wait_until(lambda: old_imu() == 2, 10.0, 'duplicate and old IMU counted')
    assert counts['placeholders'] == '0'
    for k in range(61, 120):
        play(k)
    # A flood: 100 triggers' samples in one burst (≥ 10× the rate), then in lockstep again.
    for k in range(120, 220):
        play(k, wait=False)
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(219) for m in fleet.out(node, '/fusion/odom')),
        20.0, 'the estimate of the last flooded trigger')
    for k in range(220, 260):
        play(k)
    outputs = fleet.out(node, '/fusion/odom')
    for m in outputs:
        pose, twist = m.pose.pose, m.twist.twist
        values = (pose.position.x, pose.position.y, pose.position.z, pose.orientation.w,
                  twist.linear.x, twist.linear.y, twist.linear.z, *m.pose.covariance)
        assert all(math.isfinite(v) for v in values), m
    stamps = [stamp_ns(m) for m in outputs]
    assert set(stamps) == {t_ns(k) for k in range(260)}  # one per trigger, none off the grid
    last = {stamp_ns(m): m for m in outputs}

    def error_m(k: int) -> float:
        p = last[t_ns(k)].pose.pose.position
        return float(np.linalg.norm(np.subtract([p.x, p.y, p.z], truth[k].p_smr_m)))
    errors = [error_m(k) for k in range(240, 260)]
    assert max(errors) < 20e-6, errors

    # Sensor dropout: the IMU, then the tracker go silent until /diagnostics
    # reports it; an estimate per trigger all along (a silent sensor is waited for up to its
    # timeout of rig time, so these triggers are not played one estimate at a time).
    k = 260
    for sensor, message in (('imu', 'timed out: imu'), ('tracker', '(coasting)')):
        dropped.add(sensor)
        start = k
        while message not in fleet.diagnostics(node).get('_message', ''):
            play(k, wait=False)
            time.sleep(0.003)
            k += 1
            assert k < start + 3000, f'no {message!r} on /diagnostics'
        assert fleet.diagnostics(node)['_level'] == DiagnosticStatus.WARN
        dropped.discard(sensor)
        play(k)
        k += 1
        last = {stamp_ns(m): m for m in fleet.out(node, '/fusion/odom')}
        assert set(last) >= {t_ns(i) for i in range(start, k)}
        # IMU lost: the tracker carries it; tracker lost: coasting drifts with time, so its
        # first 60 ms are bounded as a lost beam's are (test_ekf_fusion_node).
        span = range(start, k) if sensor == 'imu' else range(start, start + 60)
        assert max(error_m(i) for i in span) < (20e-6 if sensor == 'imu' else 1e-3)
    start = k
    while fleet.diagnostics(node).get('_message') != 'fusing':
        play(k)
        k += 1
        assert k < start + 2500, 'fusion did not recover'
    # Back below 100 µm within 0.5 s of rig time after the return. (Measured: ~20 µm after a
    # ~1 s coast, but ~67 µm still 0.5 s after a ~1.5 s one: the filter re-converges slowly
    # after long coasting, even on these noise-free inputs.)
    for i in range(k, k + 500):
        play(i)
        last = {stamp_ns(m): m for m in fleet.out(node, '/fusion/odom')}
        if error_m(i) < 100e-6:
            break
    assert error_m(i) < 100e-6
    assert all(math.isfinite(m.pose.pose.position.x) for m in last.values())


# -- trigger consumers: /rig/trigger, /clock (robot_motion, imu, encoders, environment) ----------
SENSORS = {'robot_motion': ('/rig/truth/odom', 1), 'imu_publisher': ('/imu/data', 2),
           'encoder_publisher': ('/joint_states', 4), 'environment_sensors': ('/env/pressure', 100)}


def test_trigger_consumers_reject_bad_triggers_and_report_a_stalled_clock(fleet):
    scenario = rig_params(load_rig_config(default_config_path())).scenario

    def trigger(stamp):
        msg = TimeReference(time_ref=time_msg(stamp), source='fpga_trigger')
        msg.header.stamp = time_msg(stamp)
        return msg

    def send(stamp):
        fleet.publish('/rig/trigger', trigger(stamp), stamp=None)
    fleet.publish('/clock', Clock(clock=time_msg(t_ns(0))), stamp=None)
    for k in range(10):
        send(t_ns(k))
    fleet.wait_out('robot_motion', '/rig/truth/odom', 10)
    for stamp in (t_ns(10) + 123, t_ns(9), t_ns(3), T0_NS - PERIOD_NS):
        send(stamp)
    # /clock going backwards and jumping ahead.
    for k in (5, 0, 10_000, 8):
        fleet.publish('/clock', Clock(clock=time_msg(t_ns(k))), stamp=None)
    send(t_ns(12))  # 10 and 11 missed
    for name in SENSORS:
        fleet.wait_counts(name, {'rejected_trigger': 2, 'triggers_out_of_order': 2,
                                 'triggers_missed': 2, 'last_trigger_index': 12})
    # A flood: 2000 triggers at 10 kHz.
    flood(fleet, 'robot_motion', '/rig/trigger', [trigger(t_ns(k)) for k in range(13, 2013)],
          10_000.0)
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(2012) for m in fleet.out('robot_motion',
                                                                '/rig/truth/odom')),
        30.0, 'truth of the last trigger')
    # Clock stall: no trigger for > 1 s → every consumer raises a WARN alarm and counts it. (A
    # loaded test process may itself have paused > 1 s between sends before: counted from here.)
    before = {name: int(fleet.diagnostics(name).get('trigger_timeouts', 0)) for name in SENSORS}

    def alarmed(name: str) -> bool:
        got = fleet.diagnostics(name)
        return (int(got.get('trigger_timeouts', 0)) > before[name]
                and got.get('_level') == DiagnosticStatus.WARN)
    for name in SENSORS:
        fleet.probe.wait_until(lambda n=name: alarmed(n), 10.0, f'{name}: stall alarm')
    assert 'no trigger' in fleet.diagnostics('imu_publisher')['_message']
    send(t_ns(2013))
    for name in SENSORS:
        fleet.wait_counts(name, {'last_trigger_index': 2013, '_level': DiagnosticStatus.OK})
    for name, (topic, decimation) in SENSORS.items():
        counts = fleet.diagnostics(name)
        missed = int(counts['triggers_missed'])
        processed = 2014 - missed  # on-grid indices 0…2013, 10 and 11 never sent
        messages = fleet.out(name, topic)
        stamps = [stamp_ns(m) for m in messages]
        assert stamps == sorted(set(stamps)), name
        assert all((s - T0_NS) % (decimation * PERIOD_NS) == 0 for s in stamps), name
        if name == 'robot_motion':
            assert len(stamps) == processed
    for m in fleet.out('robot_motion', '/rig/truth/odom')[-50:]:
        k = (stamp_ns(m) - T0_NS) // PERIOD_NS
        expected = motion_sample(scenario.robot, scenario.trajectory, k * 1e-3)
        p = m.pose.pose.position
        np.testing.assert_allclose((p.x, p.y, p.z), expected.p_smr_m, rtol=0, atol=1e-12)
    for m in fleet.out('imu_publisher', '/imu/data'):
        a, w = m.linear_acceleration, m.angular_velocity
        assert all(math.isfinite(v) for v in (a.x, a.y, a.z, w.x, w.y, w.z))
    for m in fleet.out('encoder_publisher', '/joint_states'):
        assert list(m.name) == list(JOINTS) and all(math.isfinite(v) for v in m.position)


# -- psd_adc_emulator: /rig/truth/head ----------------------------------------------------------
def test_psd_adc_emulator_rejects_bad_head_pointing_and_keeps_valid_blocks(fleet):
    node = 'psd_adc_emulator'

    def head(k, az=0.3, el=0.1, names=AXES):
        return joints_msg(names, t_ns(k), position=(az, el), velocity=(0.0, 0.0))
    for k in range(5):
        fleet.send(node, '/rig/truth/head', head(k))
    fleet.wait_out(node, '/psd/adc', 5)
    bad = [head(5, az=NAN), head(5, el=INF), head(5, names=('pan', 'tilt')),
           joints_msg(AXES, t_ns(5), position=(0.3,)),
           joints_msg(AXES, t_ns(5) + 999, position=(0.3, 0.1))]
    for msg in bad:
        fleet.send(node, '/rig/truth/head', msg)
    fleet.wait_counts(node, {'rejected_head_pointing': len(bad)})
    flood(fleet, node, '/rig/truth/head', [head(10 + k) for k in range(1000)], 10_000.0)
    for k in range(1100, 1105):
        fleet.send(node, '/rig/truth/head', head(k))
    fleet.probe.wait_until(
        lambda: any(stamp_ns(m) == t_ns(1104) for m in fleet.out(node, '/psd/adc')),
        20.0, 'the block of the last pointing')
    for m in fleet.out(node, '/psd/adc'):
        assert (m.encoding, m.height, m.step, m.is_bigendian) == ('16UC1', 4, 2 * m.width, 0)
        assert len(m.data) == m.step * m.height and m.header.frame_id == 'psd'
        assert np.frombuffer(bytes(m.data), '<u2').max() <= 4095
