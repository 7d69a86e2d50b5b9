"""The emulated devices as the rig samples them: what one node does per trigger, ROS-free.

Each device couples one sensor model to the scenario; the node is an adapter around it and the
offline runner calls the very same object, so a live run and an experiment cannot disagree.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from trackerpose_ros.core.distance_modes import DistanceMeter, DistanceModeParams, DistancePhase
from trackerpose_ros.core.encoder import EncoderParams, quantise_angle
from trackerpose_ros.core.environment import AirState, EnvironmentSensorParams, EnvironmentSensors
from trackerpose_ros.core.imu import ImuModel, ImuParams
from trackerpose_ros.core.kinematics import flange_pose_tracker
from trackerpose_ros.core.params import check_shape
from trackerpose_ros.core.psd import PsdAdc, PsdParams
from trackerpose_ros.core.reflectors import reflector
from trackerpose_ros.core.refractive_index import ciddor_group_index, ciddor_index
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.spherical import cartesian_to_spherical, lateral_offset_hv, spherical_of
from trackerpose_ros.core.tracker_head import (
    TrackerHead,
    TrackerHeadParams,
    TrackerModeParams,
    spherical_measurement,
)
from trackerpose_ros.core.tracker_status import (
    SampleStatus,
    TrackerState,
    TrackerStatusParams,
    sample_status,
    tracker_state,
)
from trackerpose_ros.core.trajectory import joint_trajectory
from trackerpose_ros.core.visibility import (
    VISIBLE,
    TargetMotion,
    VisibilityCheck,
    VisibilityParams,
    check_visibility,
    with_reflector,
)
from trackerpose_ros.core.warmup import WarmupParams, warmup_drift


class HeadSample(NamedTuple):
    """The tracker head at one trigger."""

    true_angles_rad: np.ndarray     # (2,) azimuth, elevation of the beam
    encoder_angles_rad: np.ndarray  # (2,) angle-encoder readings
    speeds_radps: np.ndarray        # (2,)
    currents_a: np.ndarray          # (2,)
    raw_distance_m: float           # interferometer, converted with the nominal index
    tau_s: float = 0.0              # scenario time of the trigger
    optical_distance_m: float = math.nan   # L·n/n0 without noise: where the ADM sets the IFM
    group_distance_m: float = math.nan     # L·n_g/n0_g without noise: what an adm tracker reads
    visibility: VisibilityCheck = VISIBLE  # range, acceptance angle, tracking limits
    trigger_ok: bool = True         # the trigger kept the minimum sample interval


class TrackerReading(NamedTuple):
    """What the tracker reports for one sample (``core.tracker_status``)."""

    status: SampleStatus
    state: TrackerState
    phase: DistancePhase
    spherical: np.ndarray | None    # (distance_m, azimuth_rad, elevation_rad) when ALL_OK

    @property
    def ok(self) -> bool:
        """A good measurement: only these go out on ``/tracker/spherical``."""
        return self.status == SampleStatus.ALL_OK


# An SMR farther than this from where the robot's flange holds it sits in a nest (the
# calibration scenarios): placed by hand, it is turned towards the tracker.
ON_FLANGE_TOLERANCE_M = 1e-6
# The SMR's orientation (the flange's) is sampled every 10 ms, the line of sight every trigger:
# at 1 rad/s the flange turns 0.6° in that time, against an acceptance angle of ±30°, and the
# forward kinematics stay off the per-trigger cost.
ORIENTATION_PERIOD_S = 0.01


class TrackerDevice:
    """Gimbal, encoders and distance meter; starts pointed at the SMR (homed on it).

    Per trigger, :meth:`trigger` moves the head and samples it (encoders, IFM count, visibility
    limits); when the PSD spot of that trigger is known, :meth:`read` gives the sample's status,
    the tracker state and, for a good sample, the raw spherical measurement. Samples must be
    read in trigger order (the distance meter is a state machine, ``core.distance_modes``).

    Parameters
    ----------
    scenario : Scenario
        Where the SMR is and what the air is.
    head : TrackerHeadParams
        Motors, encoders, interferometer.
    mode : TrackerModeParams
        ``closed_loop`` (voltages drive the motors) or ``ideal`` pointing; nominal index.
    rng : numpy.random.Generator
        Noise source of the head.
    distance : DistanceModeParams, optional
        Distance mode (default: IFM set by ADM).
    visibility : VisibilityParams, optional
        Range, acceptance angle and tracking limits; the acceptance angle is narrowed to that of
        the scenario's reflector (``errors.reflector``).
    status : TrackerStatusParams, optional
        Warm-up period and minimum sample interval.
    distance_rng : numpy.random.Generator, optional
        Noise source of the ADM (default: spawned from ``rng``).
    warmup : WarmupParams, optional
        Thermal drift of the distance and angle zeros after power-on (τ = 0; default none).
    """

    def __init__(self, scenario: Scenario, head: TrackerHeadParams, mode: TrackerModeParams,
                 rng: np.random.Generator, distance: DistanceModeParams | None = None,
                 visibility: VisibilityParams | None = None,
                 status: TrackerStatusParams | None = None,
                 distance_rng: np.random.Generator | None = None,
                 warmup: WarmupParams | None = None) -> None:
        self.scenario = scenario
        self.head_params = head
        self.mode = mode
        self.reflector = reflector(scenario.params.errors.reflector)
        self.visibility_params = with_reflector(visibility or VisibilityParams(),
                                                self.reflector.acceptance_half_angle_rad)
        self.status_params = status or TrackerStatusParams()
        self.warmup_params = warmup or WarmupParams()
        _, az0, el0 = cartesian_to_spherical(scenario.instrument_target_m(0.0))
        self.head = TrackerHead(head, rng, np.array([az0, el0]))
        self.meter = DistanceMeter(distance or DistanceModeParams(),
                                   distance_rng if distance_rng is not None else rng.spawn(1)[0])
        self.motion = TargetMotion()
        axis = np.asarray(self.visibility_params.smr_axis_flange, dtype=float)
        self._smr_axis_flange = axis / np.linalg.norm(axis)
        self._smr_in_flange_m = np.asarray(scenario.params.robot.flange_to_smr_m, dtype=float)
        self._last_taken_s: float | None = None
        self._orientation: tuple[float, np.ndarray | None] | None = None
        # The phase and group indices of the last air state (Ciddor costs ~40 µs; the air
        # changes slowly or not at all, and an equal state gives the equal indices).
        self._indices_of: tuple[tuple[object, ...], float, float] | None = None

    def _smr_axis(self, tau_s: float, target_m: np.ndarray) -> np.ndarray:
        """Direction the SMR opening faces in ``tracker``, its orientation sampled every
        ``ORIENTATION_PERIOD_S`` (an SMR in a nest faces the tracker)."""
        held = self._orientation
        if held is None or not 0.0 <= tau_s - held[0] < ORIENTATION_PERIOD_S - 1e-9:
            q_rad, _, _ = joint_trajectory(self.scenario.params.trajectory, tau_s)
            pose = flange_pose_tracker(self.scenario.params.robot, q_rad)
            on_flange_m = pose[:3, :3] @ self._smr_in_flange_m + pose[:3, 3]
            nest = np.linalg.norm(on_flange_m - self.scenario.smr_position(tau_s)) \
                > ON_FLANGE_TOLERANCE_M
            axis = None if nest else pose[:3, :3] @ self._smr_axis_flange
            held = self._orientation = (tau_s, axis)
        return -target_m if held[1] is None else held[1]

    def _indices(self, air: AirState) -> tuple[float, float]:
        """Ciddor's phase index of ``air`` and, for an ``adm`` tracker (the only reader of the
        group path), its group index (NaN otherwise)."""
        key = (air.temperature_c, air.pressure_pa, air.relative_humidity, air.co2_ppm)
        if self._indices_of is None or self._indices_of[0] != key:
            wavelength_m = self.head_params.wavelength_vac_m
            group = float(ciddor_group_index(wavelength_m, *key)) \
                if self.meter.params.mode == 'adm' else math.nan
            self._indices_of = (key, float(ciddor_index(wavelength_m, *key)), group)
        return self._indices_of[1], self._indices_of[2]  # type: ignore[index]  # set above

    def _take(self, tau_s: float) -> bool:
        """Whether the trigger at ``tau_s`` keeps the minimum interval (then it is taken)."""
        last = self._last_taken_s
        if last is not None and tau_s - last < self.status_params.min_trigger_interval_s - 1e-9:
            return False
        self._last_taken_s = tau_s
        return True

    def trigger(self, tau_s: float, dt_s: float, voltages_v: np.ndarray) -> HeadSample:
        """Move the head over the last ``dt_s`` and sample it at scenario time ``tau_s``."""
        target_m = self.scenario.instrument_target_m(tau_s)
        x_m, y_m, z_m = target_xyz = tuple(check_shape('target_m', target_m, (3,)).tolist())
        distance_m, target_az, target_el = spherical_of(x_m, y_m, z_m)
        if dt_s > 0.0:
            if self.mode.pointing_mode == 'closed_loop':
                self.head.step(voltages_v, dt_s)
            else:
                self.head.point_ideal(target_az, target_el, dt_s)
        air = self.scenario.air(tau_s)
        index, group_index = self._indices(air)
        n0 = self.mode.nominal_refractive_index
        group_distance_m = float(distance_m) * group_index / self.mode.nominal_group_index
        bias_rad = self.scenario.errors.encoder_bias_rad
        drift_m = 0.0
        if self.warmup_params.drifting:
            # The head's zeros drift while it warms up (rig time = time since power-on).
            drift_m, drift_rad = warmup_drift(self.warmup_params, tau_s)
            bias_rad = bias_rad + drift_rad
        encoder_rad = self.head.encoder_angles_rad(bias_rad)
        velocity_mps, acceleration_mps2 = self.motion.update(target_xyz, dt_s)
        visibility = check_visibility(self.visibility_params, target_xyz, velocity_mps,
                                      acceleration_mps2, self._smr_axis(tau_s, target_m))
        return HeadSample(self.head.true_angles_rad, encoder_rad,
                          self.head.speeds_radps, self.head.currents_a,
                          self.head.raw_distance_m(distance_m, index, n0) + drift_m,
                          tau_s, float(distance_m) * index / n0 + drift_m,
                          group_distance_m + drift_m, visibility, self._take(tau_s))

    def read(self, sample: HeadSample, spot_xy_m: np.ndarray) -> TrackerReading:
        """Status, state and (for a good sample) the raw ``(distance_m, azimuth_rad,
        elevation_rad)`` of ``sample``, whose PSD spot is ``spot_xy_m`` (NaN: no return)."""
        visibility = sample.visibility
        seen = not (math.isnan(spot_xy_m[0]) or math.isnan(spot_xy_m[1])) and visibility.on_target
        locked = seen and not visibility.speed_exceeded
        off_centre = seen and math.hypot(spot_xy_m[0], spot_xy_m[1]) \
            > self.status_params.spot_warning_offset_m
        distance_m = self.meter.update(sample.tau_s, locked, sample.raw_distance_m,
                                       sample.optical_distance_m, sample.group_distance_m)
        status = sample_status(sample.trigger_ok, seen, visibility.speed_exceeded,
                               visibility.speed_warning or off_centre,
                               not math.isnan(distance_m))
        state = tracker_state(sample.tau_s, self.status_params.warm_up_s, locked,
                              self.meter.phase)
        spherical = None
        if status == SampleStatus.ALL_OK:
            spherical = np.array(spherical_measurement(sample.encoder_angles_rad, spot_xy_m,
                                                       distance_m,
                                                       self.head_params.receiver_gain))
        return TrackerReading(status, state, self.meter.phase, spherical)

    def measure(self, sample: HeadSample, spot_xy_m: np.ndarray) -> np.ndarray | None:
        """The raw measurement of a good sample, ``None`` otherwise (:meth:`read` without the
        status)."""
        return self.read(sample, spot_xy_m).spherical

    def request_homing(self, tau_s: float) -> bool:
        """Start the homing procedure at scenario time ``tau_s`` (``core.distance_modes``);
        False in ``adm`` mode."""
        return self.meter.request_homing(tau_s)


class PsdDevice:
    """The returned spot on the PSD and its ADC block, from the true pointing at a trigger."""

    def __init__(self, scenario: Scenario, params: PsdParams, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.params = params
        self.psd = PsdAdc(params, rng)

    def block(self, tau_s: float, true_angles_rad: np.ndarray) -> tuple[np.ndarray, bool]:
        """ADC codes (4, n) and whether the beam was blocked at scenario time ``tau_s``."""
        rows, blocked = self.block_rows(tau_s, true_angles_rad)
        return np.array(rows, dtype=np.uint16), blocked

    def block_rows(self, tau_s: float, true_angles_rad: np.ndarray
                   ) -> tuple[list[list[int]], bool]:
        """:meth:`block` with the codes as four rows of ints (``PsdAdc.block_rows``)."""
        offset_h_m, offset_v_m = lateral_offset_hv(self.scenario.instrument_target_m(tau_s),
                                                   true_angles_rad[0], true_angles_rad[1])
        blocked = self.scenario.beam_blocked(tau_s)
        light = float(self.scenario.air(tau_s).illuminance_lx)
        ambient_h_m, ambient_v_m = self.scenario.errors.ambient_offset_hv(light, self.params)
        return self.psd.block_rows(offset_h_m + ambient_h_m, offset_v_m + ambient_v_m, light,
                                   beam_present=not blocked), blocked


class ImuDevice:
    """The flange IMU: exact specific force and rate from the true motion, plus sensor errors."""

    def __init__(self, scenario: Scenario, params: ImuParams, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.params = params
        self.model = ImuModel(params, rng)
        self.dt_s = 1.0 / params.rate_hz

    def measure(self, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(specific_force_mps2, angular_rate_radps)`` in ``imu_link``."""
        sample = self.scenario.robot(tau_s)
        return self.model.measure(sample.specific_force_imu_mps2, sample.angular_rate_imu_radps,
                                  self.dt_s)


class EncoderDevice:
    """The robot's joint encoders."""

    def __init__(self, scenario: Scenario, params: EncoderParams) -> None:
        self.scenario = scenario
        self.params = params

    def measure(self, tau_s: float) -> np.ndarray:
        """Quantised joint angles [rad] (6,)."""
        if self.scenario.table.index(tau_s) is not None:
            q_rad = self.scenario.trajectory_motion(tau_s).q_rad
        else:
            q_rad, _, _ = joint_trajectory(self.scenario.params.trajectory, tau_s)
        return quantise_angle(q_rad, self.params.resolution_bits)


class EnvironmentDevice:
    """The weather station and light sensor at the tracker."""

    def __init__(self, scenario: Scenario, params: EnvironmentSensorParams,
                 rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.sensors = EnvironmentSensors(params, rng)

    def measure(self, tau_s: float) -> AirState:
        return self.sensors.measure(self.scenario.air(tau_s))
