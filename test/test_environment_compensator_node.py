"""``environment_compensator`` run alone as a real process, fed outside messages over topics.

The node gets its own ROS domain; this process publishes ``/tracker/spherical`` and ``/env/*``
and listens to ``/tracker/point``, ``/tracker/point_cov`` and ``/diagnostics``. Every wait is on
a condition with a timeout; the node is stopped at the end.
"""

import itertools
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from rcl_interfaces.msg import Log, Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState, RelativeHumidity, Temperature

from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_index,
)
from trackerpose_ros.core.spherical import beam_basis
from trackerpose_ros.nodes.convert import joint_state, stamp_ns, time_msg
from trackerpose_ros.nodes.qos import STATUS_QOS, STREAM_QOS
from trackerpose_ros.testing.domain import DomainLease

pytestmark = pytest.mark.integration

SPHERICAL = ('distance', 'azimuth', 'elevation')
RAW = (9.87654321, 0.4321, -0.1234)
NAME = 'environment_compensator'


class Client:
    """This process's side: publishers, the received points and statuses, waiting helpers."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('compensator_test', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spherical = self.node.create_publisher(JointState, '/tracker/spherical', STREAM_QOS)
        self.env = {'temperature': self.node.create_publisher(Temperature, '/env/temperature',
                                                              STATUS_QOS),
                    'pressure': self.node.create_publisher(FluidPressure, '/env/pressure',
                                                           STATUS_QOS),
                    'humidity': self.node.create_publisher(RelativeHumidity, '/env/humidity',
                                                           STATUS_QOS)}
        self.points: dict[int, PointStamped] = {}
        self.covariances: dict[int, PoseWithCovarianceStamped] = {}
        self.statuses: list = []
        self.point_sub = self.node.create_subscription(PointStamped, '/tracker/point',
                                                       self._on_point, STREAM_QOS)
        self.cov_sub = self.node.create_subscription(
            PoseWithCovarianceStamped, '/tracker/point_cov',
            lambda msg: self.covariances.__setitem__(stamp_ns(msg.header.stamp), msg), STREAM_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      STATUS_QOS)
        # The node's log lines (rosout keeps its recent ones for late joiners).
        self.logs: list[Log] = []
        self.node.create_subscription(
            Log, '/rosout', lambda msg: self.logs.append(msg) if msg.name == NAME else None,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.stamp_ns = 2_000_000_000

    def _on_point(self, msg: PointStamped) -> None:
        self.points[stamp_ns(msg.header.stamp)] = msg

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.statuses += [s for s in msg.status if s.name.endswith(NAME)]

    def until(self, condition, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what} did not happen within {timeout_s:g} s')
            self.executor.spin_once(timeout_sec=0.01)

    def send_air(self, temperature_c: float, pressure_pa: float, humidity: float) -> None:
        stamp = time_msg(self.stamp_ns)
        for key, msg in (('temperature', Temperature(temperature=temperature_c)),
                         ('pressure', FluidPressure(fluid_pressure=pressure_pa)),
                         ('humidity', RelativeHumidity(relative_humidity=humidity))):
            msg.header.stamp = stamp
            self.env[key].publish(msg)

    def send_sample(self, values=RAW, names=SPHERICAL, advance_ns: int = 1_000_000) -> int:
        self.stamp_ns += advance_ns
        self.spherical.publish(joint_state(names, self.stamp_ns, position=values))
        return self.stamp_ns

    def arrived(self, stamp: int, timeout_s: float) -> bool:
        """Whether the point of ``stamp`` comes within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while stamp not in self.points and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return stamp in self.points

    def sample_until(self, accept, timeout_s: float, what: str) -> PointStamped:
        """Send samples (fresh stamps) until a returned point satisfies ``accept``; a sample
        whose point does not come is sent again (CI: the first one was lost once, sent when
        this writer saw the node's reader matched but the reader had not matched the writer)."""
        found = []

        def check() -> bool:
            stamp = self.send_sample()
            if self.arrived(stamp, 1.0) and accept(self.points[stamp]):
                found.append(self.points[stamp])
            return bool(found)

        self.until(check, timeout_s, what)
        return found[0]

    def latest_status(self, accept, timeout_s: float, what: str):
        start = len(self.statuses)
        self.until(lambda: any(accept(s) for s in self.statuses[start:]), timeout_s, what)
        return next(s for s in self.statuses[start:] if accept(s))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def ratio_and_direction(point: PointStamped) -> tuple[float, float, float]:
    x, y, z = point.point.x, point.point.y, point.point.z
    return (math.sqrt(x * x + y * y + z * z) / RAW[0], math.atan2(y, x),
            math.atan2(z, math.hypot(x, y)))


@pytest.fixture(scope='module')
def client():
    lease = DomainLease(range(100, 201))
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    process = subprocess.Popen(
        [sys.executable, '-m', 'trackerpose_ros.nodes.environment_compensator', '--ros-args',
         '-p', 'environment_timeout_s:=0.5'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    c = Client(lease.domain_id)
    try:
        c.until(lambda: c.spherical.get_subscription_count() > 0
                and all(p.get_subscription_count() > 0 for p in c.env.values())
                # matched, not only in the graph: a point sent before the match is lost
                and c.point_sub.get_publisher_count() > 0
                and c.cov_sub.get_publisher_count() > 0, 20.0, 'node discovery')
        c.process = process
        yield c
    finally:
        c.close()
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        lease.release()


def test_before_any_reading_points_use_the_nominal_air_and_missing_is_flagged(client):
    point = client.sample_until(lambda p: True, 5.0, 'a first point')
    ratio, az, el = ratio_and_direction(point)
    assert ratio == pytest.approx(1.0, abs=1e-15)  # n0 is Ciddor at the nominal conditions
    assert point.header.frame_id == 'tracker'
    status = client.latest_status(lambda s: 'missing' in s.message, 3.0, 'missing on diagnostics')
    assert status.level == DiagnosticStatus.WARN
    # In the log, readings not received yet at start-up are news, not a warning.
    client.until(lambda: any('not received yet' in m.msg for m in client.logs), 5.0,
                 'the start-up log line')
    first = next(m for m in client.logs if 'environment readings' in m.msg)
    assert first.level == Log.INFO and 'temperature, pressure, humidity' in first.msg


def test_matches_ciddor_over_the_range_and_keeps_the_direction(client):
    for t, p, rh in itertools.product((0.0, 20.0, 40.0), (90e3, 101325.0, 105e3),
                                      (0.1, 0.5, 0.9)):
        expected = NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, t, p, rh,
                                                           450.0)
        client.send_air(t, p, rh)
        point = client.sample_until(
            lambda msg, e=expected: abs(ratio_and_direction(msg)[0] - e) < 2e-8, 5.0,
            f'a point compensated for {t} degC, {p} Pa, {rh}')
        _, az, el = ratio_and_direction(point)
        assert (az, el) == pytest.approx(RAW[1:], abs=1e-14)
    status = client.latest_status(lambda s: s.level == DiagnosticStatus.OK, 3.0,
                                  'OK status with fresh readings')
    assert values(status)['temperature'] == '40'


def test_implausible_readings_are_rejected_and_the_last_value_kept(client):
    client.send_air(25.0, 99e3, 0.4)
    good = NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, 25.0, 99e3, 0.4,
                                                   450.0)
    client.sample_until(lambda msg: abs(ratio_and_direction(msg)[0] - good) < 2e-8, 5.0,
                        'the good readings taken')
    client.send_air(500.0 - 273.15, -5.0, 0.4)  # 500 K and a negative pressure
    status = client.latest_status(
        lambda s: int(values(s).get('rejected_pressure', 0)) >= 1
        and int(values(s).get('rejected_temperature', 0)) >= 1, 3.0, 'rejections counted')
    assert status.level == DiagnosticStatus.OK
    point = client.sample_until(lambda msg: True, 2.0, 'a point after the bad readings')
    assert ratio_and_direction(point)[0] == pytest.approx(good, abs=2e-8)


def test_stale_readings_are_flagged_and_the_last_values_kept(client):
    client.send_air(25.0, 99e3, 0.4)
    good = NOMINAL_REFRACTIVE_INDEX / ciddor_index(HENE_VACUUM_WAVELENGTH_M, 25.0, 99e3, 0.4,
                                                   450.0)
    client.sample_until(lambda msg: abs(ratio_and_direction(msg)[0] - good) < 2e-8, 5.0,
                        'fresh readings taken')
    stamp = client.send_sample(advance_ns=2_000_000_000)  # 2 s later, no reading since
    client.until(lambda: stamp in client.points, 2.0, 'the late point')
    assert ratio_and_direction(client.points[stamp])[0] == pytest.approx(good, abs=2e-8)
    status = client.latest_status(lambda s: 'stale' in s.message, 3.0, 'stale on diagnostics')
    assert status.level == DiagnosticStatus.WARN
    client.until(lambda: any('stale' in m.msg and m.level == Log.WARN for m in client.logs), 5.0,
                 'the stale warning in the log')


def test_malformed_samples_are_rejected_and_the_node_keeps_going(client):
    client.send_sample(values=(math.nan, 0.1, 0.2))
    client.send_sample(values=(1.0, 2.0), names=('distance', 'azimuth'))
    client.send_sample(values=(-1.0, 0.1, 0.2))
    client.latest_status(lambda s: int(values(s).get('rejected_spherical', 0)) >= 3, 3.0,
                         'three rejected samples')
    assert client.process.poll() is None
    point = client.sample_until(lambda msg: True, 2.0, 'a point after the bad samples')
    assert all(math.isfinite(v) for v in (point.point.x, point.point.y, point.point.z))


def ciddor(t, p, rh):
    return ciddor_index(HENE_VACUUM_WAVELENGTH_M, t, p, rh, 450.0)


def test_each_point_comes_with_its_covariance_on_point_cov(client):
    air = (23.0, 99e3, 0.4)
    factor = NOMINAL_REFRACTIVE_INDEX / ciddor(*air)
    client.send_air(*air)
    point = client.sample_until(lambda msg: abs(ratio_and_direction(msg)[0] - factor) < 2e-8,
                                5.0, 'a point compensated for the new air')
    stamp = stamp_ns(point.header.stamp)
    client.until(lambda: stamp in client.covariances, 2.0, 'the covariance of that point')
    msg = client.covariances[stamp]
    assert msg.header.frame_id == 'tracker'
    pose = msg.pose.pose
    assert (pose.position.x, pose.position.y, pose.position.z) == (
        point.point.x, point.point.y, point.point.z)
    assert (pose.orientation.x, pose.orientation.y, pose.orientation.z,
            pose.orientation.w) == (0.0, 0.0, 0.0, 1.0)
    covariance = np.array(msg.pose.covariance).reshape(6, 6)
    # No orientation is measured: identity with its variances marked -1, no cross terms.
    np.testing.assert_array_equal(covariance[3:, 3:], -np.eye(3))
    np.testing.assert_array_equal(covariance[:3, 3:], 0.0)
    np.testing.assert_array_equal(covariance[3:, :3], 0.0)
    # Position: σ_L² along the beam, (L cos el σ_az)² and (L σ_el)² across, with
    # σ_L² = (f σ_IFM)² + (L_raw σ_f)², σ_f from Ciddor's partials at the readings.
    u = PointUncertaintyParams()
    sigma_n2 = sum((((ciddor(*np.add(air, d)) - ciddor(*np.subtract(air, d))) / (2 * step))
                    * sigma) ** 2
                   for d, step, sigma in (((0.01, 0, 0), 0.01, u.temperature_sigma_c),
                                          ((0, 1.0, 0), 1.0, u.pressure_sigma_pa),
                                          ((0, 0, 1e-3), 1e-3, u.humidity_sigma)))
    sigma_f = NOMINAL_REFRACTIVE_INDEX / ciddor(*air) ** 2 * math.sqrt(sigma_n2)
    distance, az, el = RAW[0] * factor, RAW[1], RAW[2]
    b, h, v = beam_basis(az, el)
    expected = ((factor * u.ifm_sigma_m) ** 2 + (RAW[0] * sigma_f) ** 2) * np.outer(b, b) \
        + (distance * math.cos(el) * u.azimuth_sigma_rad) ** 2 * np.outer(h, h) \
        + (distance * u.elevation_sigma_rad) ** 2 * np.outer(v, v)
    np.testing.assert_allclose(covariance[:3, :3], expected, rtol=1e-6, atol=1e-20)
    status = client.latest_status(lambda s: 'weather_monitor' in values(s), 3.0,
                                  'the weather monitor mode on diagnostics')
    assert values(status)['weather_monitor'] == 'read_and_update'


def set_weather_monitor(client, mode: str) -> None:
    """SetParameters ``weather_monitor`` on the node over its service."""
    service = client.node.create_client(SetParameters, f'/{NAME}/set_parameters')
    client.until(service.service_is_ready, 10.0, 'the set_parameters service')
    future = service.call_async(SetParameters.Request(parameters=[Parameter(
        name='weather_monitor', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                     string_value=mode))]))
    client.until(future.done, 10.0, f'weather_monitor := {mode}')
    assert future.result().results[0].successful


def test_read_only_says_the_readings_are_not_applied_and_warns_of_the_gap(client):
    """read_only keeps the manual air: a status that said 'compensating with fresh readings'
    hid a 9 ppm gap (35 µm at 3.7 m) in 30 °C air. Gap expected from Ciddor."""
    set_weather_monitor(client, 'read_only')
    try:
        client.send_air(30.0, 101325.0, 0.5)
        gap = (ciddor_index(HENE_VACUUM_WAVELENGTH_M, 30.0, 101325.0, 0.5, 450.0)
               / NOMINAL_REFRACTIVE_INDEX - 1.0) * 1e6
        client.sample_until(lambda p: True, 5.0, 'a point')
        status = client.latest_status(lambda s: f'{gap:+.2f} ppm' in s.message, 5.0,
                                      f'a read_only status with the {gap:+.2f} ppm gap')
        assert status.level == DiagnosticStatus.WARN and 'not applied' in status.message
        point = client.sample_until(lambda p: True, 5.0, 'a point on the manual air')
        assert ratio_and_direction(point)[0] == pytest.approx(1.0, abs=1e-15)
    finally:
        set_weather_monitor(client, 'read_and_update')
        client.send_air(20.0, 101325.0, 0.5)


def send_phase(client, publisher, phase: str) -> None:
    """One /tracker/status message with ``distance_phase`` ``phase``, as tracker_head sends."""
    status = DiagnosticStatus(name='tracker_head: sample', values=[
        KeyValue(key='status_code', value='3'), KeyValue(key='distance_phase', value=phase)])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = time_msg(client.stamp_ns)
    publisher.publish(msg)


def radial_variance(client, point: PointStamped) -> float:
    """Variance [m²] along the line of sight of the covariance of ``point``."""
    stamp = stamp_ns(point.header.stamp)
    client.until(lambda: stamp in client.covariances, 2.0, 'the covariance of the point')
    covariance = np.array(client.covariances[stamp].pose.covariance).reshape(6, 6)[:3, :3]
    b, _, _ = beam_basis(RAW[1], RAW[2])
    return float(b @ covariance @ b)


def test_the_covariance_carries_the_zero_the_adm_set_after_a_beam_break(client):
    """An ifm_set_by_adm tracker's IFM carries one ADM reading's error from a beam break until
    the next: the radial variance grows by (f·σ₀)², σ₀ = hypot((a + b·L)/2, σ_IFM) (before,
    the covariance never included it: point NEES 17 after a break). Homing leaves σ_IFM."""
    publisher = client.node.create_publisher(DiagnosticArray, '/tracker/status', STREAM_QOS)
    client.until(lambda: publisher.get_subscription_count() > 0, 10.0, 'status subscription')
    u = PointUncertaintyParams()
    before = client.sample_until(lambda msg: True, 5.0, 'a point')
    factor = ratio_and_direction(before)[0]
    variance_before = radial_variance(client, before)
    send_phase(client, publisher, 'BOGUS')
    client.latest_status(lambda s: int(values(s).get('rejected_distance_phase', 0)) >= 1, 3.0,
                         'the malformed status rejected')
    send_phase(client, publisher, 'LOST')
    client.latest_status(lambda s: values(s).get('distance_zero') == 'adm', 3.0,
                         'the zero set by the ADM on diagnostics')
    after = client.sample_until(lambda msg: True, 5.0, 'a point after the break')
    sigma_adm = 0.5 * (u.adm_accuracy_constant_m + u.adm_accuracy_per_m * RAW[0])
    added = (factor * math.hypot(sigma_adm, u.ifm_sigma_m)) ** 2
    assert radial_variance(client, after) == pytest.approx(variance_before + added, rel=1e-6)
    send_phase(client, publisher, 'HOMING')
    client.latest_status(lambda s: values(s).get('distance_zero') == 'home', 3.0,
                         'the zero set by homing on diagnostics')
    homed = client.sample_until(lambda msg: True, 5.0, 'a point after homing')
    assert radial_variance(client, homed) == pytest.approx(
        variance_before + (factor * u.ifm_sigma_m) ** 2, rel=1e-6)
