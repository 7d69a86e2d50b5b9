"""The tracker head: two motor-driven axes, angle encoders and the interferometer.

Two pointing modes (DESIGN.md §2, "Tracker head"):

- closed loop: :meth:`TrackerHead.step` integrates both DC-motor axes (``motor.py``, exact ZOH)
  with the voltages commanded by the mirror controller;
- ideal: :meth:`TrackerHead.point_ideal` follows a target direction with a first-order lag plus
  white pointing noise, so the PSD still sees a small offset.

The measurement (DESIGN.md §2, "Geometry" and "Ranging and air"): the interferometer counts
fringes in air of index ``n`` but converts them with the nominal index ``n0``, so
``L_raw = L_true · n / n0``; the direction is the encoder angles corrected by the PSD spot,
``d = spot / (2 · receiver_gain)`` (:func:`spherical_measurement`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core import motor
from trackerpose_ros.core.motor import MotorParams
from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.randomness import NormalStream
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_GROUP_INDEX,
    NOMINAL_REFRACTIVE_INDEX,
)
from trackerpose_ros.core.spherical import direction_from_offset

ARCSEC_RAD = np.pi / (180.0 * 3600.0)

_MOTOR_FIELDS = {f.name: f for f in dataclasses.fields(MotorParams)}


def _motor_param(name: str, description: str) -> Any:
    """A field with the default, unit and range of ``MotorParams.<name>`` (cited in motor.py)."""
    f = _MOTOR_FIELDS[name]
    return param(f.default, description, f.metadata['unit'], low=f.metadata['low'],
                 high=f.metadata['high'])


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class TrackerHeadParams:
    """Tracker head (YAML prefix ``head.``): both axes, encoders, interferometer, ideal mode."""

    # Motor constants shared by both axes.
    torque_constant_nm_per_a: float = _motor_param('torque_constant_nm_per_a',
                                                   'motor torque constant k_t (both axes)')
    back_emf_v_s_per_rad: float = _motor_param('back_emf_v_s_per_rad',
                                               'motor back-EMF constant k_e (both axes)')
    resistance_ohm: float = _motor_param('resistance_ohm', 'terminal resistance R (both axes)')
    inductance_h: float = _motor_param('inductance_h', 'terminal inductance L (both axes)')
    gear_ratio: float = _motor_param('gear_ratio', 'motor turns per axis turn N (both axes)')
    voltage_limit_v: float = _motor_param('voltage_limit_v', 'amplifier output limit |u|')
    # What differs per axis: the load each motor drives.
    azimuth_inertia_kg_m2: float = _motor_param('inertia_kg_m2',
                                                'total inertia at the azimuth axis J_az')
    elevation_inertia_kg_m2: float = _motor_param('inertia_kg_m2',
                                                  'total inertia at the elevation axis J_el')
    azimuth_viscous_friction_nm_s_per_rad: float = _motor_param(
        'viscous_friction_nm_s_per_rad', 'viscous friction at the azimuth axis b_az')
    elevation_viscous_friction_nm_s_per_rad: float = _motor_param(
        'viscous_friction_nm_s_per_rad', 'viscous friction at the elevation axis b_el')
    # Angle encoders of trackers resolve about 0.07″ (Leica AT40x data sheet, "angle
    # resolution"): 2^24 counts per turn is 0.077″.
    encoder_resolution_bits: int = param(24, 'angle-encoder counts per turn, as a power of two',
                                         low=8, high=32)
    # API T3 tracker noise, Hughes et al. 2011 (DESIGN.md table): σ_az 0.49″, σ_el 0.69″.
    encoder_noise_azimuth_rad: float = param(0.49 * ARCSEC_RAD, 'azimuth angle noise σ', 'rad',
                                             low=0.0, high=1e-2)
    encoder_noise_elevation_rad: float = param(0.69 * ARCSEC_RAD, 'elevation angle noise σ',
                                               'rad', low=0.0, high=1e-2)
    # API T3, Hughes et al. 2011: σ_range 1.2 µm.
    distance_noise_m: float = param(1.2e-6, 'interferometer distance noise σ', 'm',
                                    low=0.0, high=1e-3)
    wavelength_vac_m: float = param(HENE_VACUUM_WAVELENGTH_M, 'interferometer vacuum wavelength',
                                    'm', low=300e-9, high=1700e-9)
    # A fringe is λ/2 of target travel; 2× electronic interpolation gives λ/4 ≈ 0.158 µm, the
    # IFM resolution FARO quotes for its trackers.
    ifm_resolution_m: float = param(1.58e-7, 'interferometer reading resolution', 'm',
                                    low=1e-12, high=1e-3)
    # Ideal pointing mode (assumed figures: a tracking loop of ~160 Hz bandwidth and 0.2″
    # pointing jitter, below the encoder noise).
    ideal_lag_s: float = param(1e-3, 'ideal mode: first-order pointing lag time constant', 's',
                               low=0.0, high=10.0)
    ideal_noise_rad: float = param(1e-6, 'ideal mode: white pointing noise σ per axis', 'rad',
                                   low=0.0, high=1e-2)
    receiver_gain: float = param(1.0, 'PSD spot displacement per twice the lateral offset', '',
                                 low=1e-3, high=1e3)

    def __post_init__(self) -> None:
        validate(self)


def axis_motor_params(params: TrackerHeadParams) -> tuple[MotorParams, MotorParams]:
    """The ``(azimuth, elevation)`` motor parameters built from the flat head parameters."""
    shared = dict(torque_constant_nm_per_a=params.torque_constant_nm_per_a,
                  back_emf_v_s_per_rad=params.back_emf_v_s_per_rad,
                  resistance_ohm=params.resistance_ohm, inductance_h=params.inductance_h,
                  gear_ratio=params.gear_ratio, voltage_limit_v=params.voltage_limit_v)
    azimuth = MotorParams(inertia_kg_m2=params.azimuth_inertia_kg_m2,
                          viscous_friction_nm_s_per_rad=params.azimuth_viscous_friction_nm_s_per_rad,
                          **shared)
    elevation = MotorParams(
        inertia_kg_m2=params.elevation_inertia_kg_m2,
        viscous_friction_nm_s_per_rad=params.elevation_viscous_friction_nm_s_per_rad, **shared)
    return azimuth, elevation


def encoder_step_rad(params: TrackerHeadParams) -> float:
    """Angle of one encoder count [rad]."""
    return 2.0 * np.pi / 2 ** params.encoder_resolution_bits


def wrap_angle_rad(angle_rad: np.ndarray) -> np.ndarray:
    """Angle(s) wrapped to [-π, π)."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_angle_scalar(angle_rad: float) -> float:
    """:func:`wrap_angle_rad` of one Python float (the same arithmetic)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def spherical_measurement(encoder_angles_rad: np.ndarray, spot_xy_m: np.ndarray,
                          raw_distance_m: float, receiver_gain: float
                          ) -> tuple[float, float, float]:
    """The tracker's raw spherical measurement ``(distance_m, azimuth_rad, elevation_rad)``.

    Parameters
    ----------
    encoder_angles_rad : array_like, shape (2,)
        Encoder azimuth and elevation [rad].
    spot_xy_m : array_like, shape (2,)
        PSD spot position [m]: x along the beam basis ``h``, y along ``v`` (spherical.py).
        A NaN spot (lock lost) gives NaN angles.
    raw_distance_m : float
        Interferometer reading [m] (computed with the nominal index).
    receiver_gain : float
        PSD spot displacement per twice the lateral offset.
    """
    angles = check_shape('encoder_angles_rad', encoder_angles_rad, (2,))
    spot = check_shape('spot_xy_m', spot_xy_m, (2,))
    offset_m = spot / (2.0 * receiver_gain)
    azimuth, elevation = direction_from_offset(angles[0], angles[1], offset_m, raw_distance_m)
    return float(raw_distance_m), azimuth, elevation


class TrackerHead:
    """Holds the axis states ``[current_a, speed_radps, angle_rad]`` of azimuth and elevation.

    The per-trigger arithmetic runs on Python floats (three numbers per axis: numpy's call
    overhead would cost more than the physics); the noise comes through a
    :class:`~trackerpose_ros.core.randomness.NormalStream` of ``rng``, so the draws equal those
    of successive ``rng.normal`` calls.

    Parameters
    ----------
    params : TrackerHeadParams
        Head parameters.
    rng : numpy.random.Generator
        Source of the encoder, interferometer and ideal-pointing noise.
    initial_angles_rad : array_like, shape (2,)
        Initial azimuth and elevation [rad]; the axes start at rest.
    """

    def __init__(self, params: TrackerHeadParams, rng: np.random.Generator,
                 initial_angles_rad: Sequence[float] | np.ndarray = (0.0, 0.0)) -> None:
        self.params = params
        self._noise = NormalStream(rng)
        self._motors = axis_motor_params(params)
        self._limits = tuple(m.voltage_limit_v for m in self._motors)
        self._rows: tuple[float, tuple] | None = None
        angles = check_shape('initial_angles_rad', initial_angles_rad, (2,)).tolist()
        self._state = [(0.0, 0.0, angles[0]), (0.0, 0.0, angles[1])]
        self._lagged_rad = tuple(angles)
        self._encoder_q = encoder_step_rad(params)
        self._encoder_sigma = (params.encoder_noise_azimuth_rad,
                               params.encoder_noise_elevation_rad)

    def _discrete_rows(self, dt_s: float) -> tuple:
        if self._rows is None or self._rows[0] != dt_s:
            self._rows = (dt_s, tuple(motor.discrete_rows(m, float(dt_s)) for m in self._motors))
        return self._rows[1]

    def step(self, voltages_v: np.ndarray, dt_s: float) -> np.ndarray:
        """Closed-loop mode: integrate both axes over ``dt_s`` with the voltages held (saturated).

        Returns the true angles [rad] at the end of the step.
        """
        u = check_shape('voltages_v', voltages_v, (2,)).tolist()
        rows = self._discrete_rows(dt_s)
        for axis in range(2):
            limit = self._limits[axis]
            self._state[axis] = motor.step_scalar(*self._state[axis],
                                                  min(max(u[axis], -limit), limit), rows[axis])
        self._lagged_rad = (self._state[0][2], self._state[1][2])
        return self.true_angles_rad

    def point_ideal(self, target_azimuth_rad: float, target_elevation_rad: float,
                    dt_s: float) -> np.ndarray:
        """Ideal mode: first-order lag towards the target held over ``dt_s``, plus pointing noise.

        The lag state moves by ``(1 − exp(−dt/τ))`` of the (wrapped) error; the true angles are
        the lag state plus white noise of σ ``ideal_noise_rad``. Speeds are the lag state's mean
        speed over the step, currents zero. Returns the true angles [rad].
        """
        p = self.params
        fraction = -math.expm1(-dt_s / p.ideal_lag_s) if p.ideal_lag_s > 0.0 else 1.0
        noise = self._noise.take(2).tolist()
        lagged = []
        for axis, target in enumerate((float(target_azimuth_rad), float(target_elevation_rad))):
            previous = self._lagged_rad[axis]
            now = previous + fraction * wrap_angle_scalar(target - previous)
            lagged.append(now)
            self._state[axis] = (0.0, (now - previous) / dt_s,
                                 now + p.ideal_noise_rad * noise[axis])
        self._lagged_rad = tuple(lagged)
        return self.true_angles_rad

    @property
    def true_angles_rad(self) -> np.ndarray:
        """True azimuth and elevation [rad] (multi-turn, not wrapped)."""
        return np.array([self._state[0][2], self._state[1][2]])

    @property
    def speeds_radps(self) -> np.ndarray:
        """Axis speeds [rad/s]."""
        return np.array([self._state[0][1], self._state[1][1]])

    @property
    def currents_a(self) -> np.ndarray:
        """Motor currents [A]."""
        return np.array([self._state[0][0], self._state[1][0]])

    def encoder_angles_rad(self, bias_rad: Sequence[float] | np.ndarray = (0.0, 0.0)
                           ) -> np.ndarray:
        """Encoder readings [rad]: true angles plus zero offsets ``bias_rad`` and noise, quantised
        to whole counts."""
        q = self._encoder_q
        noise = self._noise.take(2).tolist()
        return np.array([q * round((self._state[axis][2] + float(bias_rad[axis])
                                    + noise[axis] * self._encoder_sigma[axis]) / q)
                         for axis in range(2)])

    def raw_distance_m(self, true_distance_m: float, air_index: float,
                       nominal_index: float) -> float:
        """Interferometer reading [m] converted with ``nominal_index``: ``L · n / n0``.

        Plus noise σ ``distance_noise_m``, quantised to ``ifm_resolution_m``.
        """
        p = self.params
        reading = (true_distance_m * air_index / nominal_index
                   + p.distance_noise_m * self._noise.one())
        return p.ifm_resolution_m * round(reading / p.ifm_resolution_m)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class TrackerModeParams:
    """How the tracker head is driven and which index its raw distance assumes."""

    pointing_mode: str = param('ideal', 'closed_loop: motors driven by /tracker/head/command; '
                               'ideal: the head follows the SMR with a lag',
                               choices=('ideal', 'closed_loop'), read_only=True)
    nominal_refractive_index: float = param(
        NOMINAL_REFRACTIVE_INDEX, 'index n0 the interferometer assumes for the raw distance', '',
        low=1.0, high=1.001)
    # An ADM times the modulation envelope, which travels at the group velocity: its raw
    # distance is L·n_g/n0_g (distance.mode adm; the compensator's index_kind group undoes it).
    nominal_group_index: float = param(
        NOMINAL_GROUP_INDEX, 'group index n0_g the ADM assumes for the raw distance', '',
        low=1.0, high=1.001)
    # Lockstep runs: the command for trigger k (stamped t_k) drives the motors over
    # [t_k, t_k+1], so trigger k+1 waits for it (closed_loop only).
    wait_for_command: bool = param(False, 'closed_loop: move the head for trigger k+1 only once '
                                   'the command stamped t_k has arrived (lockstep); false: use '
                                   'the latest command, as hardware does', read_only=True)
    # A realtime graph's delivery delay varies by up to ~20 periods: with D > 0 the command of
    # trigger j drives the motors over [t_j+D, t_j+D+1] instead (core.command_latency).
    command_latency_triggers: int = param(0, 'closed_loop: trigger periods between a command and '
                                          'the period it drives (0: the next period); the '
                                          'controller must use the same', low=0, high=1000,
                                          read_only=True)
    command_timeout_s: float = param(1.0, 'wall time a trigger waits for its command before the '
                                     'head moves with the latest one (counted as late_commands)',
                                     's', low=0.001, high=3600.0)

    def __post_init__(self) -> None:
        validate(self)
