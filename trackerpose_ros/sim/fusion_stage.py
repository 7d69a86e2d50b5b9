"""The fusion filter on a trigger-paced stream: what ``ekf_fusion`` and the offline runner share.

:class:`FusionFrontEnd` sits between the sensor streams and
:class:`~trackerpose_ros.core.fusion_history.FusionHistory`. It knows the trigger grid and decides
*when* the estimate of trigger instant ``t_k`` is handed out, exactly once:

* *Arrival time* is the newest trigger instant seen (``/rig/trigger`` in the node, the runner's
  trigger index here, or a sample's stamp): ``/clock`` (100 Hz) is too coarse.
* *Due.* ``t_k`` is due once the tracker's sample of trigger k is known: its point, or the
  knowledge that there is none (a ``/tracker/status`` other than ``ALL_OK`` in the node: no
  target, distance not valid yet, ...; no point at trigger k in the runner). The estimate of
  ``t_k`` then goes out as soon as the history has fused every sensor it waits for up to
  ``t_k``. In ``sync_mode: arrival`` it goes out at once.
* *Output delay* (:class:`FusionOutputParams`). In ``stamp`` mode the history is told that a
  sample arrived at ``min(arrival, stamp + output_delay_s)``: a sensor delivering within
  ``output_delay_s`` is waited for; one later than ``output_delay_s`` plus its timeout looks
  silent, is not waited for, and its samples rewind the history when they come. With the default
  0 the estimate of ``t_k`` leaves with the tracker point of ``t_k`` once every sensor heard
  within its timeout has delivered up to ``t_k`` (a lockstep rig lets ``/fusion/odom`` lag by
  the sensors' delay for that, ``trigger_clock.lockstep_pipeline_triggers``), but the last
  ``delay`` seconds of a delayed IMU are missing from it (the filter predicts without them) and
  every delayed sample costs a replay of ``delay`` seconds of history. With ``output_delay_s``
  at least the largest sensor delay, fusion is exactly in stamp order, without replays, and the
  estimate leaves that much later.
* *Before the filter starts* (it needs a tracker point and an IMU and an encoder sample) an
  instant ``output_delay_s`` past due gets a placeholder (with ``await_first_samples`` only
  once the IMU and the encoders have delivered, and every sensor up to the instant: until then
  instants are held, and a lockstep rig waits for them): the newest tracker point stamped at or
  before the instant (else the nominal kinematics' point of the joint angles stamped at or
  before it, else NaN with infinite variance) with its covariance, zero twist
  with a wide covariance, so a lockstep rig never stalls. Instants before the filter's first
  estimate get theirs when it comes. One exception: when the very first due instant has a tracker
  point, it is held until a later trigger arrives, so that the IMU and encoder samples of the
  same trigger (which in a graph may come after the point) start the filter with it and it gets
  the filter's estimate, whatever the arrival order (lockstep determinism from ``t_0``). If they
  come later than the next trigger, the instant gets a placeholder then and the filter's estimate
  of it is dropped, counted as ``superseded``.

*The tracker's distance zero.* After a beam break an ``ifm_set_by_adm`` tracker's IFM carries
the error of the ADM reading that set it, a constant offset along the line of sight until the
next setting (``core.point_uncertainty.DistanceZero``, followed through the distance phases of
``/tracker/status``: :meth:`FusionFrontEnd.distance_phase`). The filter does not estimate it
(nothing else it fuses sees the range to µm) and the fused position follows the points, so it
inherits the offset in full: every estimate handed out carries ``σ₀² u uᵀ`` in its position
covariance, ``u`` the line of sight (a Schmidt "consider" term; the filter's own covariance
and gate are left as they are). *The calibration's own uncertainty* (the reflector offset, the
elevation offset, the frame: ``core.compensation.CalibrationUncertainty``) is the same kind of
error, constant over the run and common to every point, and is considered the same way when the
front end is given the calibration the points were compensated with.

The numbers the filter needs from the rig come from the rig's own parameters
(:func:`fusion_params`): the lever arm and the IMU mounting from ``RobotParams``, the output grid
from ``RigTiming``.

:class:`FusionStage` is the front end as a measurement stage of :class:`~trackerpose_ros.sim.rig
.Rig`; it records each estimate on ``/fusion/odom``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from trackerpose_ros.core.clock import NS_PER_S, RigTiming, TriggerClock
from trackerpose_ros.core.compensation import Calibration, CalibrationUncertainty
from trackerpose_ros.core.distance_modes import DistancePhase
from trackerpose_ros.core.ekf import (
    EkfParams,
    ErrorStateEkf,
    SmrEstimate,
    all_finite,
    sensor_timeout_s,
)
from trackerpose_ros.core.fusion_history import SENSORS, FusionHistory
from trackerpose_ros.core.kinematics import (
    RobotParams,
    flange_pose_tracker,
    kinematic_model,
    smr_jacobian_tracker,
    smr_position_tracker,
)
from trackerpose_ros.core.params import param, validate
from trackerpose_ros.core.point_uncertainty import DistanceZero, PointUncertaintyParams
from trackerpose_ros.core.robot_motion import quaternion_xyzw_from_rotation

# Placeholder twist before the filter starts: the SMR's speed is unknown (EkfParams'
# initial_velocity_sigma_mps is used); joint speeds of a UR10 reach 120–180 °/s (data sheet).
PLACEHOLDER_RATE_SIGMA_RADPS = math.pi
# EkfParams fields taken from the rig's parameters (see fusion_params).
DERIVED_FIELDS = ('lever_arm_m', 'imu_to_smr_xyzw', 'output_rate_hz', 'tracker_rate_hz')


@dataclass(frozen=True)
class FusionOutputParams:
    """When ``ekf_fusion`` hands out the estimate of a trigger instant."""

    output_delay_s: float = param(
        0.0, 'how long after its trigger instant an estimate may wait for delayed sensors '
        '(0: leave with the tracker point; sensors later than this plus their timeout are '
        'fused by rewinding the history)', 's', low=0.0, high=10.0)
    # A lockstep rig with both sensors running sets it (trackerpose rig): they always deliver,
    # and without placeholders the first estimates do not depend on which sample came first.
    await_first_samples: bool = param(
        False, 'until the IMU and the encoders have each delivered once, hold the estimates '
        'instead of answering with placeholders, and give a placeholder only once every '
        'sensor has delivered up to its instant')

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class FusionCalibrationParams:
    """The calibration of the points ``ekf_fusion`` fuses."""

    # trackerpose rig copies environment_compensator.calibration_file (wiring.wire_calibration).
    calibration_file: str = param(
        '', 'calibration YAML the fused points were compensated with (the '
        "environment_compensator's): its own uncertainty is added to the published position "
        'covariance (empty: none)', read_only=True)

    def __post_init__(self) -> None:
        validate(self)


def mounting(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """SMR centre in ``imu_link`` [m] and orientation ``[x, y, z, w]`` of ``smr`` in ``imu_link``.

    ``smr`` is parallel to ``tool0`` (CONTRACT.md frames; ``core.robot_motion``).
    """
    flange_imu = kinematic_model(robot, False).flange_imu
    rot = flange_imu[:3, :3]
    lever = rot.T @ (np.asarray(robot.flange_to_smr_m) - flange_imu[:3, 3])
    return lever, quaternion_xyzw_from_rotation(rot.T)


def fusion_params(params: EkfParams, robot: RobotParams, timing: RigTiming) -> EkfParams:
    """``params`` with the fields in :data:`DERIVED_FIELDS` taken from the rig."""
    lever, q = mounting(robot)
    return dataclasses.replace(params, lever_arm_m=tuple(lever.tolist()),
                               imu_to_smr_xyzw=tuple(q.tolist()),
                               output_rate_hz=timing.trigger_rate_hz,
                               tracker_rate_hz=timing.trigger_rate_hz)


def derived_conflicts(params: EkfParams, derived: EkfParams) -> list[str]:
    """Derived fields set by the user to a value other than the default and the rig's."""
    default = EkfParams()
    out = []
    for name in DERIVED_FIELDS:
        given, rig = np.asarray(getattr(params, name)), np.asarray(getattr(derived, name))
        if not np.allclose(given, np.asarray(getattr(default, name)), atol=1e-12) \
                and not np.allclose(given, rig, atol=1e-12):
            out.append(f'{name} = {np.atleast_1d(given).tolist()} (the rig gives '
                       f'{np.round(np.atleast_1d(rig), 12).tolist()})')
    return out


def nominal_fk(robot: RobotParams):
    """``fk(q) -> (SMR point, ∂p/∂q, rotation of smr in tracker)`` of the nominal kinematics
    (joint order ``joint_1`` … ``joint_6``)."""
    def fk(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (smr_position_tracker(robot, q, true=False),
                smr_jacobian_tracker(robot, q, true=False),
                flange_pose_tracker(robot, q, true=False)[:3, :3])
    return fk


@dataclass
class LinkStats:
    """Arrival of one sensor's samples, by the trigger clock."""

    count: int = 0
    latency_sum_s: float = 0.0
    latency_max_s: float = 0.0
    last_arrival_ns: int | None = None

    @property
    def latency_mean_s(self) -> float:
        return self.latency_sum_s / self.count if self.count else math.nan


class FusionFrontEnd:
    """A :class:`FusionHistory` fed on the trigger grid; see the module docstring.

    Parameters
    ----------
    params : EkfParams
        Filter parameters; :data:`DERIVED_FIELDS` are replaced by the rig's values.
    robot : RobotParams
        The robot (nominal kinematics, mounting of SMR and IMU).
    timing : RigTiming
        Trigger grid.
    output : FusionOutputParams
        Output delay.
    calibration : Calibration, optional
        The calibration the fused points were compensated with: its own uncertainty is added to
        every estimate's position covariance (module docstring).

    Every method returns the estimates to publish now, in stamp order, each instant once.
    """

    def __init__(self, params: EkfParams, robot: RobotParams, timing: RigTiming,
                 output: FusionOutputParams = FusionOutputParams(),
                 calibration: Calibration | None = None) -> None:
        self.params = fusion_params(params, robot, timing)
        uncertainty = None if calibration is None else CalibrationUncertainty(calibration)
        self.calibration_uncertainty = uncertainty if uncertainty and uncertainty.active else None
        self.clock = TriggerClock(timing)
        self.ekf = ErrorStateEkf(self.params, nominal_fk(robot))
        self.history = FusionHistory(self.ekf, self.clock.t0_ns)
        self.links = {name: LinkStats() for name in SENSORS}
        self.now_ns: int | None = None
        # Tracker points fused so far and when the last was (arrival clock): the tracker's
        # samples without a point (NO_TARGET) are no news of the SMR.
        self._points_fused = 0
        self._point_fused_ns: int | None = None
        self.published_ns: int | None = None
        self.placeholders = 0
        self.superseded = 0
        self._arrival_mode = self.params.sync_mode == 'arrival'
        self._delay_ns = 0 if self._arrival_mode else round(output.output_delay_s * NS_PER_S)
        self._await_first_samples = output.await_first_samples
        self._due: deque[int] = deque()
        self._first_point_ns: int | None = None
        # Tracker points and joint angles by stamp, for the placeholders (see _keep).
        self._points: deque[tuple[int, np.ndarray]] = deque()
        self._joints: deque[tuple[int, np.ndarray]] = deque()
        p = self.params
        self.zero = DistanceZero(PointUncertaintyParams(
            distance_mode=p.tracker_distance_mode,
            adm_accuracy_constant_m=p.tracker_adm_accuracy_constant_m,
            adm_accuracy_per_m=p.tracker_adm_accuracy_per_m, ifm_sigma_m=p.tracker_sigma_range_m))

    # -- inputs -----------------------------------------------------------------------------
    def trigger(self, t_ns: int) -> list[SmrEstimate]:
        """Trigger instant ``t_ns`` has come (the arrival clock; sensor timeouts expire)."""
        self.now_ns = t_ns if self.now_ns is None else max(self.now_ns, t_ns)
        return self._fresh(self.history.poll(self.now_ns)) + self._placeholders()

    def tracker(self, stamp_ns: int, point_m: np.ndarray | None) -> list[SmrEstimate]:
        """The tracker's sample of ``stamp_ns``: a point, or ``None`` (no lock, no point)."""
        arrival = self._arrive('tracker', stamp_ns)
        if point_m is not None:
            self._keep(self._points, stamp_ns, point_m)
            if self.published_ns is None and self._first_point_ns is None and not self._due:
                self._first_point_ns = stamp_ns
        out = self.history.add_tracker(stamp_ns, point_m, self._fed(stamp_ns, arrival))
        due = stamp_ns
        if self._arrival_mode:
            due = arrival
            out += self.history.poll(arrival + 1)
        if self._unpublished(due):
            self._due.append(due)
        return self._fresh(out) + self._placeholders()

    def distance_phase(self, phase: DistancePhase) -> None:
        """The distance phase of one tracker sample (``/tracker/status``), in time order: how
        the tracker's zero was last set (module docstring)."""
        self.zero.observe(phase)

    def imu(self, stamp_ns: int, specific_force_mps2: np.ndarray,
            angular_rate_radps: np.ndarray) -> list[SmrEstimate]:
        arrival = self._arrive('imu', stamp_ns)
        return self._fresh(self.history.add_imu(stamp_ns, specific_force_mps2,
                                                angular_rate_radps, self._fed(stamp_ns, arrival))
                           ) + self._placeholders()

    def encoders(self, stamp_ns: int, joint_angles_rad: np.ndarray) -> list[SmrEstimate]:
        arrival = self._arrive('encoders', stamp_ns)
        self._keep(self._joints, stamp_ns, joint_angles_rad)
        return self._fresh(self.history.add_encoders(stamp_ns, joint_angles_rad,
                                                     self._fed(stamp_ns, arrival))
                           ) + self._placeholders()

    # -- state ------------------------------------------------------------------------------
    def silent_s(self, sensor: str) -> float:
        """Trigger time since ``sensor`` last delivered [s]; for the tracker, since its last
        fused point (``inf``: never)."""
        last = self._point_fused_ns if sensor == 'tracker' else self.links[sensor].last_arrival_ns
        return math.inf if last is None or self.now_ns is None else (self.now_ns - last) / NS_PER_S

    def timed_out(self) -> list[str]:
        """Sensors silent for longer than their timeout."""
        return [name for name in SENSORS
                if self.silent_s(name) > sensor_timeout_s(self.params, name)]

    # -- machinery --------------------------------------------------------------------------
    def _arrive(self, sensor: str, stamp_ns: int) -> int:
        arrival = stamp_ns if self.now_ns is None else max(self.now_ns, stamp_ns)
        self.now_ns = arrival  # a sample stamped t_k: trigger k has happened
        link = self.links[sensor]
        link.count += 1
        latency_s = (arrival - stamp_ns) / NS_PER_S
        link.latency_sum_s += latency_s
        link.latency_max_s = max(link.latency_max_s, latency_s)
        link.last_arrival_ns = arrival
        return arrival

    def _fed(self, stamp_ns: int, arrival_ns: int) -> int:
        """The arrival time the history is told (see the module docstring)."""
        if self._arrival_mode:
            return arrival_ns
        return min(arrival_ns, stamp_ns + self._delay_ns)

    def _fresh(self, estimates: list[SmrEstimate]) -> list[SmrEstimate]:
        """The history's estimates not handed out yet (as placeholders), each preceded by the
        placeholders of due instants before it (before the filter's start)."""
        fused = self.history.stats.sensors['tracker'].fused
        if fused != self._points_fused:
            self._points_fused, self._point_fused_ns = fused, self.now_ns
        out = []
        for estimate in estimates:
            while self._due and self._due[0] <= estimate.stamp_ns:
                due = self._due.popleft()
                if due < estimate.stamp_ns and self._unpublished(due):
                    out.append(self._placeholder(due))
            if not self._unpublished(estimate.stamp_ns):
                self.superseded += 1
                continue
            self.published_ns = estimate.stamp_ns
            out.append(estimate)
        return [self._with_consider(estimate) for estimate in out]

    def _with_consider(self, estimate: SmrEstimate) -> SmrEstimate:
        """``estimate`` with the distance zero's variance along the line of sight and the
        calibration's covariance added to its position covariance (module docstring)."""
        if self.zero.exact and self.calibration_uncertainty is None:
            return estimate  # the usual case, at every estimate: no work
        distance_m = float(np.linalg.norm(estimate.position_m))
        if not math.isfinite(distance_m) or distance_m == 0.0:
            return estimate
        pose = estimate.pose_covariance.copy()
        if not self.zero.exact:
            sigma_m = self.zero.sigma_m(distance_m)
            u = estimate.position_m / distance_m
            pose[:3, :3] += sigma_m * sigma_m * np.outer(u, u)
        if self.calibration_uncertainty is not None:
            pose[:3, :3] += self.calibration_uncertainty.covariance(estimate.position_m)
        return dataclasses.replace(estimate, pose_covariance=pose)

    def _keep(self, samples: deque[tuple[int, np.ndarray]], stamp_ns: int,
              value: np.ndarray) -> None:
        """Remember a sample for the placeholders until the filter has started and published.
        Placeholders go out in stamp order, each after the last instant answered: of the
        samples stamped up to that instant only the newest can still be needed (a beam blocked
        for minutes before the filter starts must not pile up joint samples)."""
        if self.published_ns is not None and self.history.initialised:
            samples.clear()
            return
        samples.append((stamp_ns, value))
        answered = self.published_ns
        while answered is not None and len(samples) > 1 \
                and samples[0][0] <= samples[1][0] <= answered:
            samples.popleft()

    @staticmethod
    def _as_of(samples: deque[tuple[int, np.ndarray]], stamp_ns: int) -> np.ndarray | None:
        """The sample with the newest stamp at or before ``stamp_ns`` (of equal stamps the
        later one; ``None``: none)."""
        best = None
        for stamp, value in samples:
            if stamp <= stamp_ns and (best is None or stamp >= best[0]):
                best = (stamp, value)
        return None if best is None else best[1]

    def _placeholders(self) -> list[SmrEstimate]:
        """Placeholders of instants ``output_delay_s`` past due while the filter has not
        started; with ``await_first_samples`` only once every sensor has delivered up to the
        instant (the history's horizon has passed it), so neither whether an instant gets one
        nor what it holds depends on the arrival order."""
        out = []
        if self._await_first_samples and self.history.awaiting_first_samples:
            return out
        while self._due and self._placeholder_due(self._due[0]):
            due = self._due.popleft()
            if self._unpublished(due):
                out.append(self._with_consider(self._placeholder(due)))
        return out

    def _placeholder_due(self, due_ns: int) -> bool:
        if self.history.initialised or self.now_ns is None \
                or self.now_ns < due_ns + self._delay_ns \
                or (due_ns == self._first_point_ns and self.now_ns <= due_ns):
            return False
        if self._await_first_samples:
            horizon = self.history.horizon_ns()
            return horizon is not None and horizon >= due_ns
        return True

    def _unpublished(self, stamp_ns: int) -> bool:
        return self.published_ns is None or stamp_ns > self.published_ns

    def _placeholder(self, stamp_ns: int) -> SmrEstimate:
        p = self.params
        rotation = None
        point, joints = self._as_of(self._points, stamp_ns), self._as_of(self._joints, stamp_ns)
        if point is not None:
            position = np.asarray(point, dtype=float)
            position_cov = self.ekf.tracker_covariance(position)
        elif joints is not None:
            position, _, rotation = self.ekf.fk(joints)
            position_cov = p.initial_fk_bias_sigma_m ** 2 * np.eye(3)
        else:
            position, position_cov = np.full(3, math.nan), np.diag(np.full(3, math.inf))
        if rotation is None and joints is not None:
            rotation = self.ekf.fk(joints)[2]
        orientation = (np.asarray(p.initial_attitude_xyzw, dtype=float) if rotation is None
                       else quaternion_xyzw_from_rotation(rotation))
        pose_cov = np.zeros((6, 6))
        pose_cov[:3, :3] = position_cov
        pose_cov[3:, 3:] = p.initial_attitude_sigma_rad ** 2 * np.eye(3)
        twist_cov = np.diag([p.initial_velocity_sigma_mps ** 2] * 3
                            + [PLACEHOLDER_RATE_SIGMA_RADPS ** 2] * 3)
        self.placeholders += 1
        self.published_ns = stamp_ns
        return SmrEstimate(stamp_ns=stamp_ns, position_m=position, velocity_mps=np.zeros(3),
                           orientation_xyzw=orientation, angular_velocity_radps=np.zeros(3),
                           pose_covariance=pose_cov, twist_covariance=twist_cov, placeholder=True)


class _PointTap:
    """Stands in for the recording of a ``CompensatorStage``: records, and hands each
    ``/tracker/point`` to the fusion stage (it arrives at the trigger it was taken at)."""

    def __init__(self, recording: Any, stage: FusionStage) -> None:
        self.recording = recording
        self.stage = stage

    def add(self, name: str, stamp_s: float, value: Any) -> None:
        self.recording.add(name, stamp_s, value)
        if name == '/tracker/point':
            self.stage.on_sample(name, stamp_s, value, self.stage.index_of(stamp_s))


class FusionStage:
    """``ekf_fusion`` in the offline runner: ``/tracker/point``, ``/imu/data`` and
    ``/joint_states`` in, each estimate recorded on ``/fusion/odom`` (an :class:`SmrEstimate`).

    ``/tracker/status`` gives the distance phases; a trigger without ``/tracker/point`` is a
    sample without a point, known once a sample of a later trigger arrives (or at
    :meth:`flush`).
    ``/tracker/point`` comes from the runner's ``CompensatorStage`` through :meth:`tap`.

    Parameters
    ----------
    front_end : FusionFrontEnd
        The filter and its output rules.
    recording : Recording
        Where ``/fusion/odom`` is recorded.
    controller : MirrorControl, optional
        Gets every estimate (``set_odometry``), as ``mirror_controller`` subscribes
        ``/fusion/odom`` in the graph to reacquire from the fused direction.
    """

    def __init__(self, front_end: FusionFrontEnd, recording: Any,
                 controller: Any | None = None) -> None:
        self.front_end = front_end
        self.recording = recording
        self.controller = controller
        self._clock = front_end.clock
        self._period_s = 1.0 / front_end.clock.timing.trigger_rate_hz
        self._t0_s = front_end.clock.t0_ns / NS_PER_S
        self._k: int | None = None
        self._point_seen = False

    def tap(self, recording: Any) -> _PointTap:
        """The ``recording`` argument for a ``CompensatorStage`` feeding this stage."""
        return _PointTap(recording, self)

    def index_of(self, stamp_s: float) -> int:
        """Trigger index of a stamp [s] of the runner."""
        return round((stamp_s - self._t0_s) / self._period_s)

    def on_sample(self, topic: str, stamp_s: float, value: Any, k: int) -> None:
        if topic == '/tracker/status':
            # Only its distance phase: the runner's points say which trigger has none.
            self.front_end.distance_phase(value[2])
            return
        self._advance(k)
        front = self.front_end
        stamp_ns = self._clock.stamp_ns(self.index_of(stamp_s))
        if topic == '/tracker/point':
            self._point_seen = self._point_seen or stamp_ns == self._clock.stamp_ns(k)
            self._record(front.tracker(stamp_ns, np.asarray(value, dtype=float)))
        elif topic == '/imu/data':
            self._record(front.imu(stamp_ns, np.asarray(value[0], dtype=float),
                                   np.asarray(value[1], dtype=float)))
        elif topic == '/joint_states':
            self._record(front.encoders(stamp_ns, np.asarray(value, dtype=float)))

    def flush(self) -> None:
        """Close the last trigger (after ``Rig.run``): its estimate is handed out."""
        if self._k is not None:
            self._close_trigger()

    def _advance(self, k: int) -> None:
        if self._k is None:
            self._k = k
            self._record(self.front_end.trigger(self._clock.stamp_ns(k)))
        while self._k < k:
            self._close_trigger()
            self._k += 1
            self._point_seen = False
            self._record(self.front_end.trigger(self._clock.stamp_ns(self._k)))

    def _close_trigger(self) -> None:
        if not self._point_seen:
            self._record(self.front_end.tracker(self._clock.stamp_ns(self._k), None))
            self._point_seen = True

    def _record(self, estimates: list[SmrEstimate]) -> None:
        for estimate in estimates:
            stamp_s = estimate.stamp_ns / NS_PER_S
            self.recording.add('/fusion/odom', stamp_s, estimate)
            if self.controller is not None and all_finite(estimate.position_m):
                self.controller.set_odometry(stamp_s, estimate.position_m,
                                             estimate.velocity_mps)
