"""``ekf_fusion``: tracker point, IMU and joint encoders → ``/fusion/odom`` at every trigger.

Subscribes ``/tracker/point``, ``/imu/data``, ``/joint_states`` (by name ``joint_1`` …
``joint_6``), ``/rig/trigger`` (the arrival clock and the output grid: ``/clock`` is 100 Hz) and
``/tracker/status`` (one per tracker sample, same stamp and delay as the point: a sample that is
not ``ALL_OK`` has no point, so the estimate of its instant need not wait for one). Publishes
one ``nav_msgs/Odometry`` per trigger instant ``t_k``, stamped ``t_k``: pose and twist of the
SMR centre in ``tracker``, ``child_frame_id: smr``, covariances from the filter; also while
the beam is blocked (IMU and encoders carry it) and, before the filter has started, a
placeholder (the tracker point).
When each estimate leaves is set by ``output_delay_s`` (``sim.fusion_stage``): 0 (default)
publishes it with the tracker point; a delay at least as long as the sensors' transport delays
fuses them in stamp order before publishing, at that latency (a lockstep rig with delayed sensors
sets it, and lets ``/fusion/odom`` lag that much: ``trackerpose_ros.wiring``).

Bad input (NaN, missing joints, stamps off the trigger grid, a point in another frame) is
rejected and counted; duplicates, out-of-order, too-late samples, gate rejections, per-sensor
latency, silence and NIS go to ``/diagnostics`` with the CPU time per callback.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from trackerpose_ros.calibration.files import load_calibration
from trackerpose_ros.core.clock import RigTiming, TriggerClock
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.core.fusion_history import SENSORS
from trackerpose_ros.core.kinematics import RobotParams
from trackerpose_ros.core.tracker_status import SampleStatus
from trackerpose_ros.graph import TRACKER_FRAME
from trackerpose_ros.nodes.convert import (
    distance_phase,
    finite,
    imu_values,
    joint_values,
    odometry,
    sample_status_code,
    stamp_ns,
)
from trackerpose_ros.nodes.diagnostics import OK, WARN, Diagnostics
from trackerpose_ros.nodes.params import ParameterError, declare_dataclass
from trackerpose_ros.nodes.qos import STREAM_QOS
from trackerpose_ros.nodes.runner import main_for
from trackerpose_ros.nodes.sampling import TriggerInput
from trackerpose_ros.sim.fusion_stage import (
    FusionCalibrationParams,
    FusionFrontEnd,
    FusionOutputParams,
    derived_conflicts,
    fusion_params,
)

JOINT_NAMES = tuple(f'joint_{i}' for i in range(1, 7))


class EkfFusionNode(Node):
    def __init__(self) -> None:
        super().__init__('ekf_fusion')
        timing = declare_dataclass(self, RigTiming)
        robot = declare_dataclass(self, RobotParams, 'robot.')
        params = declare_dataclass(self, EkfParams)
        output = declare_dataclass(self, FusionOutputParams)
        calibration_file = declare_dataclass(self, FusionCalibrationParams).calibration_file
        try:
            calibration = load_calibration(calibration_file) if calibration_file else None
        except ValueError as exc:
            raise ParameterError(f'parameter calibration_file: {exc}') from None
        conflicts = derived_conflicts(params, fusion_params(params, robot, timing))
        if conflicts:
            raise ParameterError(f'parameter {conflicts[0]}: it follows from robot.* and '
                                 'trigger_rate_hz; leave it unset')
        self._startup_only = {n for n, _ in self.get_parameters_by_prefix('').items()
                              if n != 'use_sim_time'}
        self.add_on_set_parameters_callback(self._on_set)
        self.front = FusionFrontEnd(params, robot, timing, output, calibration)
        self.clock = TriggerClock(timing)
        self.cpu_s = {'sum': 0.0, 'max': 0.0, 'calls': 0}
        self.diagnostics = Diagnostics(self, 'ekf_fusion', refresh=self._report)
        self.publisher = self.create_publisher(Odometry, '/fusion/odom', STREAM_QOS)
        self.msg = Odometry()  # refilled per estimate (building one costs ~100 µs)
        self.trigger = TriggerInput(self, timing, self.diagnostics, self._on_trigger)
        self.create_subscription(PointStamped, '/tracker/point', self._on_point, STREAM_QOS)
        self.create_subscription(DiagnosticArray, '/tracker/status', self._on_status,
                                 STREAM_QOS)
        self.create_subscription(Imu, '/imu/data', self._on_imu, STREAM_QOS)
        self.create_subscription(JointState, '/joint_states', self._on_joints, STREAM_QOS)
        p = self.front.params
        self.get_logger().info(
            f'sync_mode {p.sync_mode}, history {p.history_s:g} s, output delay '
            f'{output.output_delay_s:g} s, gate {p.gate_probability:g}, lever arm '
            f'{[round(v, 6) for v in p.lever_arm_m]} m, IMU {p.imu_rate_hz:g} Hz, encoders '
            f'{p.encoder_rate_hz:g} Hz, output {p.output_rate_hz:g} Hz, calibration '
            f'{calibration_file or "none"}')

    def _on_set(self, parameters: list) -> SetParametersResult:
        mine = [p.name for p in parameters if p.name in self._startup_only]
        if mine:
            return SetParametersResult(successful=False, reason=f'{", ".join(mine)}: read at '
                                       'start-up only; restart ekf_fusion to change')
        return SetParametersResult(successful=True)

    # -- callbacks: message → arrays → front end → Odometry ---------------------------------
    def _on_trigger(self, k: int, t_ns: int) -> None:
        self._run(self.front.trigger, t_ns)

    def _on_point(self, msg: PointStamped) -> None:
        t_ns = self._stamp(msg, 'tracker_point')
        if t_ns is None:
            return
        if msg.header.frame_id not in ('', TRACKER_FRAME):
            self.diagnostics.reject('tracker_point', f'frame {msg.header.frame_id!r}, expected '
                                    f'{TRACKER_FRAME!r}')
            return
        p = msg.point
        try:
            point = finite((p.x, p.y, p.z), 'tracker point')
        except ValueError as exc:
            self.diagnostics.reject('tracker_point', f'{exc}; taken as no point at {t_ns} ns')
            point = None
        self._run(self.front.tracker, t_ns, point)

    def _on_status(self, msg: DiagnosticArray) -> None:
        t_ns = self._stamp(msg, 'tracker_status')
        if t_ns is None:
            return
        try:
            code = sample_status_code(msg)
        except ValueError as exc:
            self.diagnostics.reject('tracker_status', str(exc))
            return
        try:
            phase = distance_phase(msg)
        except ValueError as exc:
            self.diagnostics.reject('distance_phase', str(exc))
        else:
            if phase is not None:
                self.front.distance_phase(phase)
        if code != SampleStatus.ALL_OK:
            self._run(self.front.tracker, t_ns, None)

    def _on_imu(self, msg: Imu) -> None:
        t_ns = self._stamp(msg, 'imu')
        if t_ns is None:
            return
        try:
            force, rate = imu_values(msg)
        except ValueError as exc:
            self.diagnostics.reject('imu', str(exc))
            return
        self._run(self.front.imu, t_ns, force, rate)

    def _on_joints(self, msg: JointState) -> None:
        t_ns = self._stamp(msg, 'joint_states')
        if t_ns is None:
            return
        try:
            q = joint_values(msg, JOINT_NAMES)
        except ValueError as exc:
            self.diagnostics.reject('joint_states', str(exc))
            return
        self._run(self.front.encoders, t_ns, q)

    def _stamp(self, msg, key: str) -> int | None:
        t_ns = stamp_ns(msg.header.stamp)
        if self.clock.index_of(t_ns) is None:
            self.diagnostics.reject(key, f'stamp {t_ns} ns is not on the trigger grid')
            return None
        return t_ns

    def _run(self, method, *args) -> None:
        start = time.thread_time()
        estimates = method(*args)
        for e in estimates:
            self.publisher.publish(odometry(e.stamp_ns, e.position_m, e.orientation_xyzw,
                                            e.velocity_mps, e.angular_velocity_radps,
                                            e.pose_covariance, e.twist_covariance,
                                            out=self.msg))
        spent = time.thread_time() - start
        self.cpu_s['sum'] += spent
        self.cpu_s['max'] = max(self.cpu_s['max'], spent)
        self.cpu_s['calls'] += 1

    # -- diagnostics ------------------------------------------------------------------------
    def _report(self) -> None:
        """Bring the values and the status up to date (called right before each publication)."""
        front, d = self.front, self.diagnostics
        stats = front.history.stats
        for name in SENSORS:
            s, link = stats.sensors[name], front.links[name]
            for key in ('received', 'fused', 'rejected', 'forced', 'empty', 'duplicates',
                        'out_of_order', 'too_late'):
                d.set(f'{name}.{"gate_rejected" if key == "rejected" else key}',
                      getattr(s, key))
            if name != 'imu':  # the IMU drives the prediction: no innovation to normalise
                d.set(f'{name}.nis_mean', f'{s.nis_mean:.3f}')
            d.set(f'{name}.latency_mean_ms', f'{1e3 * link.latency_mean_s:.3f}')
            d.set(f'{name}.latency_max_ms', f'{1e3 * link.latency_max_s:.3f}')
            d.set(f'{name}.silent_s', f'{front.silent_s(name):.3f}')
        for key in ('rewinds', 'replayed', 'outputs'):
            d.set(key, getattr(stats, key))
        # How many gate rejections a consistent filter makes (report.checks).
        d.set('gate_probability', front.params.gate_probability)
        d.set('placeholders', front.placeholders)
        d.set('superseded', front.superseded)
        d.set('published_stamp_ns', front.published_ns)
        calls = self.cpu_s['calls']
        d.set('cpu_per_callback_mean_us', f'{1e6 * self.cpu_s["sum"] / calls:.1f}' if calls
              else 'nan')
        d.set('cpu_per_callback_max_us', f'{1e6 * self.cpu_s["max"]:.1f}')
        silent = front.timed_out()
        if not front.history.initialised:
            d.status(WARN, 'waiting for a tracker point, an IMU and an encoder sample')
        elif silent:
            d.status(WARN, f'timed out: {", ".join(silent)}'
                     + (' (coasting)' if 'tracker' in silent else ''))
        else:
            d.status(OK, 'fusing')
        if silent and not math.isinf(front.silent_s(silent[0])):
            self.get_logger().warning(d.message, throttle_duration_sec=5.0)


main = main_for(EkfFusionNode, 'ekf_fusion')

if __name__ == '__main__':
    main()
