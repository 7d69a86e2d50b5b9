"""``environment_compensator``: ``/tracker/spherical`` + ``/env/*`` → ``/tracker/point``.

Each raw spherical sample becomes the compensated SMR centre in ``tracker``, stamped as the
sample (CONTRACT.md): the distance times ``n0 / n(T, p, RH)`` from the latest air readings (as
``weather_monitor`` says), then the calibrated corrections of ``calibration_file`` if one is set
(``core.compensation``). Implausible readings are rejected with a warning and the last valid value
kept; missing or stale readings put a WARN status on ``/diagnostics``; a point is never NaN.

The same point with its covariance goes to ``/tracker/point_cov`` (same stamp, frame
``tracker``): the position block from the ranging, angle and index uncertainties of the
``uncertainty.`` parameters (``core.point_uncertainty``); no orientation is measured, so the
orientation is the identity and its covariance diagonal is −1 (the "no estimate" marker REP-145
uses for ``sensor_msgs/Imu``), which no filter can mistake for a measurement. The distance
phases on ``/tracker/status`` say how the tracker's IFM was last set (by the ADM after a beam
break, or by homing), whose uncertainty the covariance carries (``core.point_uncertainty``,
"The distance zero").
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Illuminance, JointState, RelativeHumidity, Temperature

from trackerpose_ros.calibration.files import load_calibration
from trackerpose_ros.core.clock import RigTiming
from trackerpose_ros.core.compensation import (
    Calibration,
    CompensatorParams,
    EnvironmentCompensator,
)
from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams
from trackerpose_ros.graph import TRACKER_FRAME
from trackerpose_ros.nodes.convert import (
    distance_phase,
    joint_values,
    point_stamped,
    set_stamp,
    stamp_ns,
)
from trackerpose_ros.nodes.diagnostics import OK, WARN, Diagnostics
from trackerpose_ros.nodes.params import ParameterBinding, ParameterError, declare_dataclass
from trackerpose_ros.nodes.qos import STATUS_QOS, STREAM_QOS
from trackerpose_ros.nodes.runner import main_for

SPHERICAL = ('distance', 'azimuth', 'elevation')
# Reading, topic, message type, field.
READINGS = (('temperature', '/env/temperature', Temperature, 'temperature'),
            ('pressure', '/env/pressure', FluidPressure, 'fluid_pressure'),
            ('humidity', '/env/humidity', RelativeHumidity, 'relative_humidity'),
            ('illuminance', '/env/illuminance', Illuminance, 'illuminance'))


# Pose covariance (x, y, z, rot x, rot y, rot z), row-major: the rotation block marked unknown.
UNKNOWN_ORIENTATION = np.diag([0.0, 0.0, 0.0, -1.0, -1.0, -1.0])


# A read_only monitor's manual air this far off the readings' index costs ≥ 1 µm per metre.
READ_ONLY_WARN_PPM = 1.0


class EnvironmentCompensatorNode(Node):
    def __init__(self) -> None:
        super().__init__('environment_compensator')
        timing = declare_dataclass(self, RigTiming)
        self.binding = ParameterBinding(self, CompensatorParams, on_change=self._on_params)
        params = self.binding.value
        self.uncertainty = ParameterBinding(self, PointUncertaintyParams, 'uncertainty.',
                                            on_change=self._on_uncertainty)
        try:
            calibration = (load_calibration(params.calibration_file) if params.calibration_file
                           else Calibration())
        except ValueError as exc:
            raise ParameterError(f'parameter calibration_file: {exc}') from None
        try:
            self.compensator = EnvironmentCompensator(params, calibration,
                                                      timing.trigger_rate_hz,
                                                      self.uncertainty.value)
        except ValueError as exc:
            raise ParameterError(f'parameter index_model: {exc}') from None
        self.diagnostics = Diagnostics(self, 'environment_compensator')
        self.diagnostics.set('index_model', f'{params.index_model} ({params.index_kind})')
        self.diagnostics.set('weather_monitor', params.weather_monitor)
        sections = [n for n in ('index', 'sphere', 'coordinates', 'illumination', 'vibration')
                    if getattr(calibration, n) is not None]
        if 'index' in sections and params.index_model != 'regression':
            # Only the regression model reads it (index_model is read-only: it stays unused).
            sections[0] = f'index unused by index_model {params.index_model}'
        self.diagnostics.set('calibration', ', '.join(sections) or 'none')
        self.state: dict[str, str] | None = None
        self.read_only_gap: str | None = None  # reported gap (read_only, readings fresh)
        self.publisher = self.create_publisher(PointStamped, '/tracker/point', STREAM_QOS)
        self.msg = PointStamped()  # refilled per sample
        self.cov_publisher = self.create_publisher(PoseWithCovarianceStamped, '/tracker/point_cov',
                                                   STREAM_QOS)
        self.cov_msg = PoseWithCovarianceStamped()  # refilled per sample
        self.cov_msg.header.frame_id = TRACKER_FRAME
        self.cov_msg.pose.pose.orientation.w = 1.0
        self.covariance = UNKNOWN_ORIENTATION.copy()
        self.create_subscription(JointState, '/tracker/spherical', self._on_spherical,
                                 STREAM_QOS)
        self.create_subscription(DiagnosticArray, '/tracker/status', self._on_status, STREAM_QOS)
        self.diagnostics.set('distance_zero', self.compensator.zero.set_by)
        for quantity, topic, msg_type, field in READINGS:
            self.create_subscription(
                msg_type, topic, lambda msg, q=quantity, f=field: self._on_reading(q, msg, f),
                STATUS_QOS)
        self.get_logger().info(
            f'{params.index_model} ({params.index_kind} index), n0 = '
            f'{params.nominal_refractive_index:.9f}, calibration: '
            f'{params.calibration_file or "none"} ({", ".join(sections) or "no sections"}), '
            f'weather monitor: {params.weather_monitor} (threshold '
            f'{params.refraction_update_threshold_ppm:g} ppm)')

    def _on_params(self, params: CompensatorParams) -> None:
        self.compensator.params = params
        self.diagnostics.set('weather_monitor', params.weather_monitor)
        self._report_index()
        if self.state is not None:
            self._report(self.state)  # the same readings, perhaps another weather monitor

    def _on_uncertainty(self, uncertainty: PointUncertaintyParams) -> None:
        self.compensator.uncertainty = uncertainty

    def _on_reading(self, quantity: str, msg, field: str) -> None:
        value = getattr(msg, field)
        try:
            taken = self.compensator.set_reading(quantity, stamp_ns(msg.header.stamp) * 1e-9,
                                                 value)
        except ValueError as exc:
            self.diagnostics.reject(quantity, f'{exc}; last valid value kept')
            return
        if not taken:
            self.diagnostics.count(f'{quantity}_ignored')
            return
        self.diagnostics.count(f'{quantity}_readings')
        self.diagnostics.set(quantity, f'{value:g}')
        self._report_index()

    def _on_status(self, msg: DiagnosticArray) -> None:
        try:
            phase = distance_phase(msg)
        except ValueError as exc:
            self.diagnostics.reject('distance_phase', str(exc))
            return
        if phase is None:
            return  # a tracker that does not say: its zero is taken as it started
        self.compensator.zero.observe(phase)
        self.diagnostics.set('distance_zero', self.compensator.zero.set_by)

    def _report_index(self) -> None:
        self.diagnostics.set('distance_factor', f'{self.compensator.factor:.12f}')
        self.diagnostics.set('refractive_index', f'{self.compensator.index:.10f}')
        self.diagnostics.set('reading_index', f'{self.compensator.reading_index:.10f}')

    def _on_spherical(self, msg: JointState) -> None:
        try:
            distance_m, azimuth_rad, elevation_rad = joint_values(msg, SPHERICAL)
            if distance_m <= 0.0:
                raise ValueError(f'distance {distance_m!r} m is not positive')
        except ValueError as exc:
            self.diagnostics.reject('spherical', str(exc))
            return
        t_ns = stamp_ns(msg.header.stamp)
        point = self.compensator.compensate(t_ns * 1e-9, distance_m, azimuth_rad, elevation_rad)
        if not all(math.isfinite(v) for v in point):
            self.diagnostics.reject('spherical', f'compensation gave {point.tolist()}')
            return
        self.publisher.publish(point_stamped(point, t_ns, TRACKER_FRAME, out=self.msg))
        self.covariance[:3, :3] = self.compensator.covariance(distance_m, azimuth_rad,
                                                              elevation_rad)
        msg = self.cov_msg
        set_stamp(msg.header.stamp, t_ns)
        position = msg.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in point)
        msg.pose.covariance = self.covariance.ravel()
        self.cov_publisher.publish(msg)
        self.diagnostics.count('points')
        state = self.compensator.environment_state(t_ns * 1e-9)
        if state != self.state or (not state and self._read_only_gap() != self.read_only_gap):
            self._report(state)

    def _read_only_gap(self) -> str | None:
        """:attr:`EnvironmentCompensator.unapplied_ppm` as reported (``read_only`` only)."""
        gap_ppm = self.compensator.unapplied_ppm
        return None if gap_ppm is None else f'{gap_ppm:+.2f}'

    def _report(self, state: dict[str, str]) -> None:
        starting = self.state is None
        self.state = state
        self.read_only_gap = self._read_only_gap()
        if not state and self.read_only_gap is not None:
            self._report_read_only(self.read_only_gap)
            return
        if not state:
            self.diagnostics.status(OK, 'compensating with fresh readings')
            self.get_logger().info('environment readings: all fresh, compensating with them')
            return
        text = ', '.join(f'{q} {s}' for q, s in state.items()) + \
            ' (missing: manual value used; stale: last value kept; extrapolated: outside the ' \
            "regression's fitted range)"
        self.diagnostics.status(WARN, text)
        if starting and set(state.values()) == {'missing'}:
            # Every rig start: the first points come before the first readings (10 Hz, and
            # in lockstep reading_lag_s behind). Worth a WARN only once readings were expected.
            self.get_logger().info(f'environment readings: {", ".join(state)} not received yet; '
                                   'manual values until they arrive')
            return
        self.get_logger().warning(f'environment readings: {text}')

    def _report_read_only(self, gap_ppm: str) -> None:
        """Fresh readings that ``read_only`` does not apply: the gap between the readings' index
        and the applied manual one (WARN above :data:`READ_ONLY_WARN_PPM`)."""
        text = (f'readings fresh but not applied (weather_monitor read_only): the manual air '
                f'is in use, the readings\' index differs by {gap_ppm} ppm')
        if abs(float(gap_ppm)) > READ_ONLY_WARN_PPM:
            self.diagnostics.status(WARN, text)
            self.get_logger().warning(f'environment readings: {text}')
        else:
            self.diagnostics.status(OK, text)
            self.get_logger().info(f'environment readings: {text}')


main = main_for(EnvironmentCompensatorNode, 'environment_compensator')

if __name__ == '__main__':
    main()
