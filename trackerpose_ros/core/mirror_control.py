"""The tracking mirror controller of both head axes, per trigger: PSD spot → motor voltages.

Per centroid of trigger ``k`` (DESIGN.md §1, data flow), :meth:`MirrorControl.update`:

1. **Spot → pointing error.** The spot ``s = (x, y)`` [m] is ``2 · receiver_gain`` times the SMR's
   lateral offset from the beam (``core.spherical``: ``x`` along ``h``, ``y`` along ``v``). The
   target direction is :func:`~trackerpose_ros.core.spherical.direction_from_offset` of that
   offset at the tracker distance ``L`` (the latest ``/tracker/spherical`` reading, before it
   ``initial_distance_m``); the error is that direction minus the encoder angles, so to first
   order ``e_az = x / (2 g L cos el)``, ``e_el = y / (2 g L)``.
2. **Controller.** One controller per axis, chosen by ``controller`` (``pid``: ``core.pid``,
   ``lqr``: ``core.lqr``, each axis designed on its own motor, ``fuzzy``: ``core.fuzzy``), with
   ``dt`` from the stamps. **Switch at runtime** (:meth:`MirrorControl.configure`): each axis's
   new controller starts in its own steady state at the *steady feedback voltage* ``v̄`` — the
   mean controller output (voltage minus feedforward) over the last ``STEADY_VOLTAGE_WINDOW_S``
   of lock — at zero error (``initialise(v̄, 0)``: the PID's integral, the LQR's integral with
   its observer at the fixed point, the fuzzy controller's fading bias hold ``v̄``); the error of
   the next centroid reaches it as a measurement, which it corrects with its own dynamics.
   Not the last voltage: the LQR's and the fuzzy controller's outputs carry their state
   feedback and chatter from trigger to trigger (σ ≈ 15 mV and 2 mV on the default trajectory),
   and a PID integral that takes over one such sample holds it as a bias — with k_p = 36 V/rad
   the 7 mV the LQR handed over held the beam 190 µrad (1.5 mm of spot at 4 m) off, unwound over
   seconds (k_i / k_p = 1 s⁻¹). Not the last error either: taken over as an operating point it
   is balanced by the new controller's integral, and the LQR took 0.2–0.5 s (its integral mode)
   instead of two triggers to remove the PID's steady lag of ≈ 70 µm. So the beam is kept where
   it was, not the voltage: the first command after a switch differs from the last by the
   chatter and by the new controller's answer to the error.
3. **Lock.** The spot is NaN while the signal is below the lock threshold. Lock states:

   ``LOCKED``       the PSD error drives the loop; the target direction (encoder + error) feeds a
                    constant-acceleration predictor (:class:`DirectionPredictor`);
   ``HOLDING``      the first ``hold_time_s`` without a spot: the loop follows the predictor's
                    dead reckoning (last direction, rate and acceleration), which rides out short
                    dropouts without a change of plan;
   ``REACQUIRING``  later: the loop slews to the predicted target direction, from the fused
                    odometry (``/fusion/odom``, position + velocity · age) when an estimate younger
                    than ``odom_timeout_s`` exists, with that prediction's rate and acceleration
                    as the feedforward, else from the dead reckoning (extrapolated at most
                    ``extrapolation_limit_s``, then held);
   ``SEARCHING``    with ``search``, after ``search_after_s`` more: the loop scans an Archimedean
                    spiral (``core.target_search``) around the predicted direction of the search's
                    start; while fresh odometry comes in, around the moving odometry prediction.
                    A pass ends beyond ``search_radius_rad`` and the next starts at the centre
                    (``searches`` counts the passes). The feedforward is the spiral's own rate and
                    acceleration (known exactly; the PID then only corrects).

   Without a spot the error is the predicted direction minus the encoder angles. The loop is
   ``LOCKED`` again at the first finite spot; the outage's length (loss → relock) is
   ``reacquisition_time_s``, that of the search (start → relock) ``search_time_s``.

   **Relock after** ``REACQUIRING`` **or** ``SEARCHING``: the predictor restarts at the measured
   direction with the target motion of the reference the loop was following — the odometry's
   when fresh, else the dead reckoning's (none after a search: it was wrong, or there would have
   been no search) — and the controllers start again at the steady feedback voltage of before
   the loss, as after a switch. The predictor's state is as old as the outage, and its
   steady-state gains, designed for an estimate one period old, would turn the extrapolation's
   miss into rate and acceleration: the default trajectory with the beam blocked for 0.5 s at
   τ = 1 s, reacquired from the odometry, relocked 4.9 mrad in elevation from the dead
   reckoning's prediction, the predicted acceleration rose to 3.5 rad/s² in 15 triggers and its
   feedforward drove the PID's spot 2.8 mm off (the LQR's and the fuzzy controller's 0.68 mm).
   The integrals hold what they integrated against a prediction while no spot was seen (the
   PID's by 0.55 mV in azimuth there: ≈ 190 µm RMS of spot still 0.3–1 s after the relock).

The command of trigger ``k`` drives the motors from ``t_k`` to ``t_{k+1}`` (sim/rig.py). With
``command_latency_triggers`` D > 0 it drives them from ``t_{k+D}`` (``core.command_latency``): the
update then takes the head's speeds and currents as well, predicts the head angles at ``t_{k+D}``
from the commands still in flight, and uses the error against the target direction predicted for
``t_{k+D}`` (and the feedforward of the motion then).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.command_latency import SentCommands, predict_angles
from trackerpose_ros.core.direction_predictor import DirectionPredictor
from trackerpose_ros.core.fuzzy import FuzzyParams, FuzzyPd
from trackerpose_ros.core.lqr import LqrController, LqrParams, lqr_preset
from trackerpose_ros.core.motor import MotorParams
from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.pid import Pid, PidParams
from trackerpose_ros.core.spherical import cartesian_to_spherical, direction_from_offset_hv
from trackerpose_ros.core.target_search import spiral_scan
from trackerpose_ros.core.tracker_head import (
    TrackerHeadParams,
    axis_motor_params,
    wrap_angle_rad,
    wrap_angle_scalar,
)

CONTROLLERS = ('pid', 'lqr', 'fuzzy')
# By default the distance (and the fused pose) used for the centroid of t_k is the newest one
# stamped t_k−2 or earlier.
DISTANCE_LAG_TRIGGERS = 2
# The steady feedback voltage a new controller starts from is the mean controller output over
# this long. Measured on the default trajectory (0.5–3.15 s, seed 42, azimuth): the LQR's
# output chatters by σ ≈ 15 mV from trigger to trigger; its mean over 20 / 50 / 100 / 200 ms is
# 0.76 / 0.40 / 0.32 / 0.28 mV RMS from the integral of a PID run on the same trajectory, and
# the fuzzy controller's and the PID's own 0.1 s means are 0.28 mV from it (the PID's
# proportional share). 0.1 s is well inside the PID's integral time k_p / k_i = 1 s.
STEADY_VOLTAGE_WINDOW_S = 0.1


class LockState(Enum):
    LOCKED = 0
    HOLDING = 1
    REACQUIRING = 2
    SEARCHING = 3


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class MirrorControlParams:
    """``mirror_controller``'s own parameters (YAML prefix none)."""

    controller: str = param('pid', 'tracking controller of both axes', choices=CONTROLLERS)
    lqr_weights: str = param('custom', 'LQR weighting: custom = the lqr.* parameters, paper = '
                             'Q = diag(1000, 100, 10, 1), R = 0.1', choices=('custom', 'paper'))
    # The default trajectory keeps the SMR 3.6–4.2 m from the tracker (core.trajectory).
    initial_distance_m: float = param(4.0, 'distance assumed until the first /tracker/spherical',
                                      'm', low=0.01, high=1000.0)
    hold_time_s: float = param(0.05, 'lock lost: follow the dead reckoning this long before '
                               'reacquiring', 's', low=0.0, high=100.0)
    odom_timeout_s: float = param(0.1, 'reacquire from /fusion/odom only if it is younger than '
                                  'this', 's', low=0.0, high=100.0)
    # Lockstep: the trigger clock lets /fusion/odom lag lockstep_pipeline_triggers behind, and
    # a delayed head link delays /tracker/spherical, so the inputs a command uses must be older
    # than that (the orchestrator sets both; see add_distance and set_odometry).
    distance_lag_triggers: int = param(DISTANCE_LAG_TRIGGERS, 'update of t_k uses the newest '
                                       '/tracker/spherical distance stamped at least this many '
                                       'trigger periods before t_k', low=1, high=100000)
    odometry_lag_triggers: int = param(DISTANCE_LAG_TRIGGERS, 'update of t_k uses the newest '
                                       '/fusion/odom stamped at least this many trigger periods '
                                       'before t_k', low=1, high=100000)
    extrapolation_limit_s: float = param(1.0, 'dead reckoning extrapolates at most this long, '
                                         'then holds the direction', 's', low=0.0, high=100.0)
    # Angle-encoder noise of the head: API T3, 0.49" / 0.69" (core.tracker_head).
    predictor_noise_rad: float = param(3.0e-6, 'predictor: noise of the measured direction σ',
                                       'rad', low=1e-12, high=1.0)
    # The default trajectory's direction jerk is 0.17 rad/s³ RMS (measured on /rig/truth/odom).
    # σ_j = 0.3 (0.05 before) halves the PID's spot error there (130 → 70 µm RMS, 3 s, seed 42)
    # and predicts 2–3× closer over 10–30 periods of command latency; σ_j = 1 would track
    # tighter still but its noisier acceleration sends the LQR's dead reckoning astray in a
    # 0.5 s occlusion (no relock; experiments/control.py).
    predictor_jerk_radps3: float = param(0.3, 'predictor: white jerk of the direction σ_j',
                                         'rad/s^3', low=1e-9, high=1e6)
    feedforward: bool = param(True, "add the voltage that moves the axis at the predicted "
                              "target rate and acceleration to the controller's output")
    # Target search (core.target_search; a laser tracker's spiral search).
    search: bool = param(True, 'scan a spiral around the predicted direction when reacquiring '
                         'finds no spot')
    # The control experiment's 0.5 s occlusion (hold_time_s 0.05) relocks at the beam's return,
    # 0.45 s into REACQUIRING, with PID, LQR and fuzzy (seed 42): 1 s, twice that, leaves it
    # and outages the prediction rides out untouched (their runs stay bit-identical).
    search_after_s: float = param(1.0, 'time in REACQUIRING without a spot before the search '
                                  'starts', 's', low=0.0, high=100.0)
    # 10 mm at 5 m: a robot stopping somewhere near its prediction; 8× the 1 mm error the
    # fusion's 0.5 s coasting is held to (experiments/fusion.py), at 4 m. A pass takes
    # ≈ π R² / (pitch · speed) = 6.3 s (6.6 s to R + pitch / 2).
    search_radius_rad: float = param(2.0e-3, 'largest angular radius of the search spiral',
                                     'rad', low=1e-6, high=0.5)
    # Capture: the spot within ≈ ±1 mm of the PSD centre (its ±0.9 mm linear range, paper
    # Table 2), a lateral offset of 1 mm / (2 · receiver_gain) = 0.5 mm, 100 µrad at 5 m
    # (200 µrad capture diameter). Half the diameter passes within 50 µrad of every direction.
    search_pitch_rad: float = param(1.0e-4, 'radial spacing of the spiral\'s turns (below the '
                                    'capture diameter)', 'rad', low=1e-7, high=0.1)
    # The PID's velocity loop crosses over near k_p / k_e = 36 / 0.0522 ≈ 690 rad/s: at the
    # relock the head runs on by ≈ V / 690 + 1–2 triggers of V · dt, 50–70 µrad at 0.02 rad/s,
    # below the 100 µrad capture radius at 5 m. The motors follow easily: the spiral's largest
    # acceleration 2 V² / b = 50 rad/s² (b = pitch / 2π) needs 1.7 V of the 24 V (core.motor:
    # J = 2e-4 kg·m², R = 9.08 Ω, k_t = 0.0522 N·m/A; stall 690 rad/s²).
    search_speed_radps: float = param(0.02, 'angular speed of the beam along the search spiral',
                                      'rad/s', low=1e-6, high=10.0)

    command_latency_triggers: int = param(0, 'trigger periods between a command and the period '
                                          'it drives; must equal tracker_head\'s (0: the next '
                                          'period; see core.command_latency)', low=0, high=1000,
                                          read_only=True)

    wait_for_encoders: bool = param(False, 'lockstep: handle a centroid only once the head '
                                    'encoder sample of its trigger has arrived, so the command '
                                    'does not depend on the arrival order')

    def __post_init__(self) -> None:
        validate(self)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class ControllerParams:
    """Everything :class:`MirrorControl` is built from."""

    control: MirrorControlParams = MirrorControlParams()
    pid: PidParams = PidParams()
    lqr: LqrParams = LqrParams()
    fuzzy: FuzzyParams = FuzzyParams()
    # The head the loop is designed for (motors, receiver gain): tracker_head's head.* values.
    model: TrackerHeadParams = TrackerHeadParams()


def controller_params(groups: dict[type, Any]) -> ControllerParams:
    """:class:`ControllerParams` from ``mirror_controller``'s parameter objects by class (as
    ``schema.node_parameters`` returns them)."""
    return ControllerParams(control=groups[MirrorControlParams], pid=groups[PidParams],
                            lqr=groups[LqrParams], fuzzy=groups[FuzzyParams],
                            model=groups[TrackerHeadParams])


def build_axis_controllers(params: ControllerParams, dt_s: float) -> list[Any]:
    """The two controllers (azimuth, elevation) of ``params.control.controller``."""
    name = params.control.controller
    if name == 'pid':
        return [Pid(params.pid), Pid(params.pid)]
    if name == 'fuzzy':
        return [FuzzyPd(params.fuzzy), FuzzyPd(params.fuzzy)]
    weights = params.lqr if params.control.lqr_weights == 'custom' else lqr_preset('paper')
    return [LqrController(weights, motor, dt_s) for motor in axis_motor_params(params.model)]


def feedforward_v(rate_radps: float, acceleration_radps2: float, motor: MotorParams) -> float:
    """Voltage [V] that moves the axis at ``rate_radps`` and ``acceleration_radps2``.

    From the motor model (``core.motor``) with ``L di/dt`` neglected: ``J ω̇ = N k_t i − b ω`` and
    ``u = R i + N k_e ω``, so ``u = R (J ω̇ + b ω) / (N k_t) + N k_e ω``.
    """
    n = motor.gear_ratio
    current_a = (motor.inertia_kg_m2 * acceleration_radps2
                 + motor.viscous_friction_nm_s_per_rad * rate_radps) \
        / (n * motor.torque_constant_nm_per_a)
    return motor.resistance_ohm * current_a + n * motor.back_emf_v_s_per_rad * rate_radps


def pointing_error_rad(spot_xy_m: np.ndarray, encoder_angles_rad: np.ndarray,
                       distance_m: float, receiver_gain: float) -> np.ndarray:
    """Target direction minus the encoder angles (az, el) [rad] for a PSD spot."""
    spot = check_shape('spot_xy_m', spot_xy_m, (2,)).tolist()
    angles = check_shape('encoder_angles_rad', encoder_angles_rad, (2,)).tolist()
    return np.array(pointing_error_scalar(*spot, *angles, distance_m, receiver_gain))  # type: ignore[arg-type,call-arg]


def pointing_error_scalar(spot_x_m: float, spot_y_m: float, azimuth_rad: float,
                          elevation_rad: float, distance_m: float,
                          receiver_gain: float) -> tuple[float, float]:
    """:func:`pointing_error_rad` on Python floats (the per-trigger path)."""
    scale = 1.0 / (2.0 * receiver_gain)
    az, el = direction_from_offset_hv(azimuth_rad, elevation_rad, spot_x_m * scale,
                                      spot_y_m * scale, distance_m)
    return wrap_angle_scalar(az - azimuth_rad), wrap_angle_scalar(el - elevation_rad)


class MirrorControl:
    """Both axes' tracking loop with lock handling; the offline runner's ``HeadController``.

    Parameters
    ----------
    params : ControllerParams
        Controller choice, lock handling and the controllers' parameter groups.
    dt_s : float
        Trigger period [s]: design period of the LQR and the predictor, and the ``dt`` of the
        first update.
    """

    def __init__(self, params: ControllerParams, dt_s: float) -> None:
        if not dt_s > 0.0:
            raise ValueError(f'dt_s [s] must be positive, got {dt_s!r}')
        self.dt_s = float(dt_s)
        self.params = params
        self.motors = axis_motor_params(params.model)
        self.controllers = build_axis_controllers(params, self.dt_s)
        self.predictor = DirectionPredictor(self.dt_s, params.control.predictor_noise_rad,
                                            params.control.predictor_jerk_radps3)
        self.distance_m = params.control.initial_distance_m
        self._distances: deque[tuple[float, float]] = deque(
            maxlen=params.control.distance_lag_triggers + 64)
        self.odometry: tuple[float, np.ndarray, np.ndarray] | None = None
        self._odometries: deque[tuple[float, np.ndarray, np.ndarray]] = deque(
            maxlen=params.control.odometry_lag_triggers + 64)
        self.voltages_v = np.zeros(2)
        self.error_rad = np.zeros(2)
        # The controllers' outputs (feedback voltages, az and el) of the last locked updates.
        self._feedback_v: deque[tuple[float, float]] = deque(
            maxlen=max(1, round(STEADY_VOLTAGE_WINDOW_S / self.dt_s)))
        # Target rate and acceleration ((ω_az, ω_el), (α_az, α_el)) of the last update.
        self.motion: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
        self.lock_state = LockState.LOCKED
        self.lost_at_s: float | None = None
        self.reacquisition_time_s = math.nan
        self.outages = 0
        # The search: passes started, duration of the last one (start → relock), its start [s]
        # and centre (az, el) [rad], completed passes of the current one, and its motion.
        self.searches = 0
        self.search_time_s = math.nan
        self.search_started_s = math.nan
        self.search_centre_rad = np.zeros(2)
        self._search_passes = 0
        self._search_motion: tuple = ((0.0, 0.0), (0.0, 0.0))
        self.stamp_s: float | None = None
        self.sent = self._sent_commands(params)

    def _sent_commands(self, params: ControllerParams) -> SentCommands | None:
        latency = params.control.command_latency_triggers
        return SentCommands(latency, self.dt_s) if latency else None

    def configure(self, params: ControllerParams) -> None:
        """New parameters at runtime; the new controllers start at the steady feedback voltage
        (:attr:`steady_feedback_v`, see the module text), which keeps the beam where it was."""
        if params.control.command_latency_triggers != \
                self.params.control.command_latency_triggers:
            self.sent = self._sent_commands(params)
        self.params = params
        self.motors = axis_motor_params(params.model)
        self.controllers = build_axis_controllers(params, self.dt_s)
        self._hand_over()

    @property
    def steady_feedback_v(self) -> np.ndarray:
        """The steady part of the feedback voltages (az, el) [V]: the mean controller output
        over the last ``STEADY_VOLTAGE_WINDOW_S`` of lock (zero before any)."""
        if not self._feedback_v:
            return np.zeros(2)
        return np.array(self._feedback_v).mean(axis=0)

    def _hand_over(self) -> None:
        """Start each axis's controller in its steady state at :attr:`steady_feedback_v`."""
        for controller, voltage_v in zip(self.controllers, self.steady_feedback_v.tolist(),
                                         strict=True):
            controller.initialise(voltage_v, 0.0)

    def set_distance(self, distance_m: float) -> None:
        """Use this tracker distance [m] from now on."""
        if not (math.isfinite(distance_m) and distance_m > 0.0):
            raise ValueError(f'distance_m [m] must be positive and finite, got {distance_m!r}')
        self.distance_m = float(distance_m)

    def add_distance(self, stamp_s: float, distance_m: float) -> None:
        """A tracker distance [m] measured at ``stamp_s`` (``/tracker/spherical``).

        :meth:`update` of ``t_k`` uses the newest distance stamped at least
        ``distance_lag_triggers`` periods before ``t_k``: the sample of ``t_k−1`` is still being
        published by the head while the centroid of ``t_k`` arrives, so a shorter lag would
        make the command depend on the arrival order (the distance moves by µm per ms; the lag
        costs nothing).
        """
        if not (math.isfinite(distance_m) and distance_m > 0.0):
            raise ValueError(f'distance_m [m] must be positive and finite, got {distance_m!r}')
        self._distances.append((float(stamp_s), float(distance_m)))

    def _select_lagged_inputs(self, stamp_s: float) -> None:
        cutoff = stamp_s - (self.params.control.distance_lag_triggers - 0.5) * self.dt_s
        while self._distances and self._distances[0][0] <= cutoff:
            self.distance_m = self._distances.popleft()[1]
        cutoff = stamp_s - (self.params.control.odometry_lag_triggers - 0.5) * self.dt_s
        while self._odometries and self._odometries[0][0] <= cutoff:
            self.odometry = self._odometries.popleft()

    def set_odometry(self, stamp_s: float, position_m: np.ndarray,
                     velocity_mps: np.ndarray) -> None:
        """A fused SMR position [m] and velocity [m/s] in ``tracker`` at ``stamp_s``
        (``/fusion/odom``).

        As with :meth:`add_distance`, :meth:`update` of ``t_k`` uses the newest estimate stamped
        at least ``odometry_lag_triggers`` periods before ``t_k``: the estimate of ``t_k−1`` may
        still be on its way while the centroid of ``t_k`` arrives (longer with delayed sensors,
        which ekf_fusion waits for), and the one it uses must not depend on the arrival order
        (lockstep determinism).
        """
        p = check_shape('position_m', position_m, (3,))
        v = check_shape('velocity_mps', velocity_mps, (3,))
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            raise ValueError('odometry position and velocity must be finite')
        self._odometries.append((float(stamp_s), p, v))

    def _feedforward_v(self, motion: tuple) -> tuple[float, float]:
        """Feedforward voltages for the target motion ``((ω_az, ω_el), (α_az, α_el))``."""
        if not self.params.control.feedforward:
            return 0.0, 0.0
        rates, accelerations = motion
        return tuple(feedforward_v(rates[i], accelerations[i], self.motors[i]) for i in range(2))  # type: ignore[return-value]

    def _target_motion(self, stamp_s: float) -> tuple:
        """The predictor's target rate and acceleration ``((ω_az, ω_el), (α_az, α_el))``; zero
        once it holds."""
        if not self.predictor.started or \
                stamp_s - self.predictor.stamp_s > self.params.control.extrapolation_limit_s:
            return (0.0, 0.0), (0.0, 0.0)
        (_, w_az, a_az), (_, w_el, a_el) = self.predictor.extrapolate_axes(stamp_s)
        return (w_az, w_el), (a_az, a_el)

    def _fresh_odometry(self, stamp_s: float) -> bool:
        """Whether an odometry estimate younger than ``odom_timeout_s`` exists at ``stamp_s``."""
        return self.odometry is not None \
            and 0.0 <= stamp_s - self.odometry[0] <= self.params.control.odom_timeout_s

    def _odometry_direction(self, stamp_s: float,
                            encoder_angles_rad: np.ndarray) -> np.ndarray | None:
        """Direction (az, el) [rad] of the odometry's prediction for ``stamp_s`` (unwrapped next
        to the encoder angles), None without an estimate younger than ``odom_timeout_s``."""
        if not self._fresh_odometry(stamp_s):
            return None
        at_s, position, velocity = self.odometry  # type: ignore[misc]
        _, az, el = cartesian_to_spherical(position + velocity * (stamp_s - at_s))
        return encoder_angles_rad + wrap_angle_rad(np.array([az, el]) - encoder_angles_rad)

    def _odometry_motion(self, stamp_s: float) -> tuple | None:
        """Rate and acceleration ``((ω_az, ω_el), (α_az, α_el))`` of the odometry's predicted
        direction at ``stamp_s``, None without an estimate younger than ``odom_timeout_s``.

        The prediction is the straight line at the fused velocity; its direction's rate and
        (geometric) acceleration are central differences over one trigger period.
        """
        if not self._fresh_odometry(stamp_s):
            return None
        at_s, position, velocity = self.odometry  # type: ignore[misc]
        h = self.dt_s
        directions = [cartesian_to_spherical(position + velocity * (stamp_s + t - at_s))[1:]
                      for t in (-h, 0.0, h)]
        steps = [[wrap_angle_scalar(float(later[i] - earlier[i])) for i in range(2)]
                 for earlier, later in zip(directions[:-1], directions[1:], strict=True)]
        return (tuple((steps[0][i] + steps[1][i]) / (2.0 * h) for i in range(2)),
                tuple((steps[1][i] - steps[0][i]) / h ** 2 for i in range(2)))

    def _relock_motion(self, stamp_s: float) -> tuple:
        """The target motion ``((ω_az, ω_el), (α_az, α_el))`` the predictor restarts with at a
        relock after ``REACQUIRING`` or ``SEARCHING``: the odometry's when fresh, else the dead
        reckoning's when reacquiring, else none (the search's dead reckoning was wrong)."""
        motion = self._odometry_motion(stamp_s)
        if motion is not None:
            return motion
        if self.lock_state == LockState.REACQUIRING:
            return self._target_motion(stamp_s)
        return (0.0, 0.0), (0.0, 0.0)

    def _predicted_direction(self, stamp_s: float, encoder_angles_rad: np.ndarray) -> np.ndarray:
        if self.lock_state == LockState.REACQUIRING:
            odometry = self._odometry_direction(stamp_s, encoder_angles_rad)
            if odometry is not None:
                return odometry
        if not self.predictor.started:
            return encoder_angles_rad
        return self.predictor.predict(stamp_s, self.params.control.extrapolation_limit_s)

    def _start_search(self, stamp_s: float, centre_rad: np.ndarray) -> None:
        self.lock_state = LockState.SEARCHING
        self.search_started_s = float(stamp_s)
        self.search_centre_rad = centre_rad
        self._search_passes = 0
        self.searches += 1

    def _search_direction(self, stamp_s: float, ahead_s: float,
                          encoder_angles_rad: np.ndarray) -> list[float]:
        """The spiral's direction (az, el) [rad] for ``stamp_s + ahead_s``; sets its motion."""
        p = self.params.control
        odometry = self._odometry_direction(stamp_s + ahead_s, encoder_angles_rad)
        if odometry is not None:
            self.search_centre_rad = odometry
        offset, rate, acceleration, passes = spiral_scan(
            stamp_s - self.search_started_s, p.search_radius_rad, p.search_pitch_rad,
            p.search_speed_radps)
        self.searches += passes - self._search_passes  # type: ignore[assignment]
        self._search_passes = passes  # type: ignore[assignment]
        az, el = self.search_centre_rad.tolist()
        # Transverse (h, v) to (az, el): h = Δaz · cos el, v = Δel (core.spherical's basis).
        scale = 1.0 / math.cos(el)
        self._search_motion = ((float(rate[0]) * scale, float(rate[1])),
                               (float(acceleration[0]) * scale, float(acceleration[1])))
        return [az + float(offset[0]) * scale, el + float(offset[1])]

    def _angles_ahead(self, stamp_s: float, angles: tuple[float, float],
                      speeds_radps: np.ndarray | None,
                      currents_a: np.ndarray | None) -> tuple[float, float]:
        """With a command latency D: the head angles at ``stamp_s + D·dt`` after the commands
        still in the pipeline (``core.command_latency``)."""
        if speeds_radps is None or currents_a is None:
            raise ValueError('command_latency_triggers > 0 needs the head speeds_radps and '
                             'currents_a')
        speeds = check_shape('speeds_radps', speeds_radps, (2,)).tolist()
        currents = check_shape('currents_a', currents_a, (2,)).tolist()
        if not all(math.isfinite(x) for x in speeds + currents):
            raise ValueError(f'head speeds and currents must be finite, got {speeds + currents!r}')
        states = [(currents[axis], speeds[axis], angles[axis]) for axis in range(2)]
        return predict_angles(states, self.sent.in_pipeline(stamp_s), self.motors, self.dt_s)  # type: ignore[union-attr]

    def update(self, stamp_s: float, spot_xy_m: np.ndarray, encoder_angles_rad: np.ndarray,
               speeds_radps: np.ndarray | None = None,
               currents_a: np.ndarray | None = None) -> np.ndarray:
        """Voltages (azimuth, elevation) [V] for the centroid stamped ``stamp_s`` [s].

        ``spot_xy_m`` is NaN without lock; ``encoder_angles_rad``, ``speeds_radps`` and
        ``currents_a`` are the head's angles, axis speeds and motor currents at the same trigger
        (speeds and currents are needed only with ``command_latency_triggers`` > 0: the error is
        then taken ``D`` periods ahead, see ``core.command_latency``).
        """
        spot_x, spot_y = check_shape('spot_xy_m', spot_xy_m, (2,)).tolist()
        angles = check_shape('encoder_angles_rad', encoder_angles_rad, (2,))
        az, el = angles.tolist()
        if not (math.isfinite(az) and math.isfinite(el)):
            raise ValueError(f'encoder_angles_rad must be finite, got {[az, el]!r}')
        dt_s = self.dt_s if self.stamp_s is None else stamp_s - self.stamp_s
        if not dt_s > 0.0:
            raise ValueError(f'stamp {stamp_s!r} s is not after the last one ({self.stamp_s!r} s)')
        self._select_lagged_inputs(stamp_s)
        ahead_s = self.params.control.command_latency_triggers * self.dt_s
        ahead = (az, el) if self.sent is None else self._angles_ahead(
            stamp_s, (az, el), speeds_radps, currents_a)
        if math.isfinite(spot_x) and math.isfinite(spot_y):
            error = pointing_error_scalar(spot_x, spot_y, az, el, self.distance_m,
                                          self.params.model.receiver_gain)
            if self.lock_state != LockState.LOCKED:
                self.reacquisition_time_s = stamp_s - self.lost_at_s  # type: ignore[operator]
                if self.lock_state == LockState.SEARCHING:
                    self.search_time_s = stamp_s - self.search_started_s
                if self.lock_state != LockState.HOLDING:
                    self.predictor.restart(*self._relock_motion(stamp_s))
                    self._hand_over()
                self.lock_state = LockState.LOCKED
            self.predictor.update(stamp_s, (az + error[0], el + error[1]))
            if self.sent is not None:
                # The measured target direction moved on by the predictor's rate and
                # acceleration over D periods, against the head angles then.
                now, later = (self.predictor.extrapolate_axes(t)
                              for t in (stamp_s, stamp_s + ahead_s))
                error = tuple(angle + error[axis] + later[axis][0] - now[axis][0] - ahead[axis]
                              for axis, angle in enumerate((az, el)))
        else:
            if self.lock_state == LockState.LOCKED:
                self.lock_state = LockState.HOLDING
                self.lost_at_s = stamp_s
                self.outages += 1
            p = self.params.control
            searching = self.lock_state == LockState.SEARCHING and p.search
            if stamp_s - self.lost_at_s >= p.hold_time_s and not searching:  # type: ignore[operator]
                self.lock_state = LockState.REACQUIRING
            reference = angles if self.sent is None else np.array(ahead)
            if self.lock_state == LockState.REACQUIRING and p.search \
                    and stamp_s - self.lost_at_s >= p.hold_time_s + p.search_after_s:  # type: ignore[operator]
                self._start_search(stamp_s, self._predicted_direction(stamp_s + ahead_s,
                                                                      reference))
            if self.lock_state == LockState.SEARCHING:
                predicted = self._search_direction(stamp_s, ahead_s, reference)
            else:
                predicted = self._predicted_direction(stamp_s + ahead_s, reference).tolist()
            error = (predicted[0] - ahead[0], predicted[1] - ahead[1])
        if self.lock_state == LockState.SEARCHING:
            self.motion = self._search_motion
        else:
            odometry = self._odometry_motion(stamp_s + ahead_s) \
                if self.lock_state == LockState.REACQUIRING else None
            self.motion = odometry if odometry is not None \
                else self._target_motion(stamp_s + ahead_s)
        feedforward = self._feedforward_v(self.motion)
        feedback = tuple(controller.update(error[axis], dt_s)
                         for axis, controller in enumerate(self.controllers))
        if self.lock_state == LockState.LOCKED:
            self._feedback_v.append(feedback)
        self.voltages_v = np.array([feedforward[axis] + feedback[axis] for axis in range(2)])
        self.error_rad = np.array(error)
        self.stamp_s = float(stamp_s)
        if self.sent is not None:
            self.sent.add(stamp_s, self.voltages_v)  # type: ignore[arg-type]
        return self.voltages_v.copy()

    def command(self, stamp_s: float, spot_xy_m: np.ndarray, head: Any) -> np.ndarray:
        """``HeadController`` (sim/rig.py): :meth:`update` with the head sample's encoders."""
        return self.update(stamp_s, spot_xy_m, head.encoder_angles_rad, head.speeds_radps,
                           head.currents_a)

    def on_sample(self, topic: str, stamp_s: float, value: Any, k: int) -> None:
        """``MeasurementStage`` (sim/rig.py): take the distance of ``/tracker/spherical``."""
        if topic == '/tracker/spherical':
            self.add_distance(stamp_s, float(value[0]))
