"""PID tracking controller of one head axis: filtered derivative, saturation, anti-windup.

The controller sees the pointing error ``e`` [rad] (the PSD spot divided by ``2 L × receiver gain``)
and returns the motor voltage [V], applied from the next trigger on. Discretisation at the trigger
period ``dt``:

    P[k] = k_p e[k]
    D[k] = (T_f D[k−1] + k_d (e[k] − e[k−1])) / (T_f + dt)     backward Euler of k_d s / (T_f s + 1)
    v[k] = P[k] + I[k] + D[k],     u[k] = clip(v[k], ±u_max)
    I[k+1] = I[k] + dt k_i e[k] unless u is saturated and e pushes further   (conditional), or
    I[k+1] = I[k] + dt (k_i e[k] + (u[k] − v[k]) / T_t)       (back-calculation)

Default tuning (on the model of :mod:`trackerpose_ros.core.head_model`, MotorParams defaults).
Between the back-EMF corner ``1/τ_m = k_t k_e / (J R) ≈ 1.5 rad/s`` and the electrical corner the
axis is a double integrator ``b/s²`` with ``b = k_t / (J R) ≈ 28.7 rad/s² per V``. With
``C(s) = k_d (s + z_1)(s + z_2) / s`` the loop is ``≈ b k_d / s`` around crossover, so
``ω_c = b k_d``. On the rig's timing (the command of trigger ``k`` drives the motor over
``[t_k, t_{k+1}]``) the loop delay is 1 ms: half a period of hold, half a period of the backward
difference. The crossover is chosen to keep ≈ 60° of phase margin even if the command comes one
trigger late (2 ms, a realtime run under load): ``ω_c = 230 rad/s``, ``k_d = 8.0 V·s/rad``.
The zeros sit far below crossover — ``z_1 = 1.5 rad/s`` on the back-EMF pole, ``z_2 = 3 rad/s`` —
because with the integral the loop has two integrators, and then the error of a step has zero net
area: the integral returns the area of the rise as overshoot. Low zeros return it as a slow tail
of ≈ 0.4 % × ``z_2`` [rad/s] of the step instead of a hump; ``z_2 = 3 rad/s`` keeps that tail at
1.2 % (6 µm of spot), below the 2 % settling band by ≈ 2.5 σ of the rig's spot noise. Hence
``k_p = k_d (z_1 + z_2) = 36 V/rad`` and ``k_i = k_d z_1 z_2 = 36 V/(rad·s)``. The derivative
filter ``T_f = 0.1 ms`` is short because its lag costs overshoot; with 0.2 µrad of PSD noise the
command noise is still only ≈ 2 mV rms. On the model with the rig's timing: phase margin 73°,
gain margin 17 dB, peak sensitivity 1.25; the 0.5 mm spot step at 4 m (62.5 µrad) overshoots
1.2 % and settles (2 %) in 11 ms. One trigger late: 60°, 10.5 dB, 1.58; 6 % and 15 ms. Zero
steady-state error at a constant target rate.

The price of the low zeros is a small acceleration constant ``K_a = k_i / k_e ≈ 690 s⁻²``: a
target accelerating at ``α`` lags by up to ``α / K_a`` (0.5 rad/s² → ≈ 0.7 mrad, ≈ 4 mm of spot
at 4 m) unless the caller adds the feedforward of the target's motion. A tuning search on the model
(differential evolution over the four gains, one trigger late) found no PID with the step inside
10 % / 50 ms that lags a 0.5 rad/s² target by less than ≈ 2 mm of spot; allowing 20 % overshoot
brings it to ≈ 0.45 mm. :mod:`trackerpose_ros.core.lqr` does better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_control_step, param, validate


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class PidParams:
    """Gains in angle units (error in rad, output in V); defaults tuned as in the module text."""

    kp_v_per_rad: float = param(36.0, 'proportional gain k_p', 'V/rad', low=0.0, high=1e7)
    ki_v_per_rad_s: float = param(36.0, 'integral gain k_i', 'V/(rad*s)', low=0.0, high=1e9)
    kd_v_s_per_rad: float = param(8.0, 'derivative gain k_d', 'V*s/rad', low=0.0, high=1e5)
    derivative_time_constant_s: float = param(1.0e-4, 'derivative filter time constant T_f',
                                              's', low=0.0, high=10.0)
    # DC-max 26 S nominal voltage (motor.MotorParams.voltage_limit_v).
    output_limit_v: float = param(24.0, 'output saturation |u|', 'V', low=1e-3, high=1000.0)
    # Conditional integration by default: with back-calculation the one-sample saturation of the
    # derivative kick of a large step unwinds the integral and slows the whole approach.
    anti_windup: str = param('conditional', 'anti-windup scheme',
                             choices=('conditional', 'back_calculation'))
    # Åström & Hägglund (PID Controllers, 1995, §3.5): T_t ≈ sqrt(T_i T_d) = sqrt(1.0 × 0.22) s.
    tracking_time_constant_s: float = param(0.47, 'back-calculation time constant T_t', 's',
                                            low=1e-6, high=100.0)

    def __post_init__(self) -> None:
        validate(self)


class PidState(NamedTuple):
    """Controller memory: integral and derivative terms [V], last error [rad] (NaN: none yet)."""

    integral_v: float = 0.0
    derivative_v: float = 0.0
    previous_error_rad: float = math.nan


def pid_step(state: PidState, error_rad: float, dt_s: float,
             params: PidParams) -> tuple[PidState, float]:
    """One PID update; returns the new state and the saturated voltage [V]."""
    check_control_step(error_rad, dt_s)
    previous = error_rad if math.isnan(state.previous_error_rad) else state.previous_error_rad
    tf = params.derivative_time_constant_s
    derivative = (tf * state.derivative_v
                  + params.kd_v_s_per_rad * (error_rad - previous)) / (tf + dt_s)
    unsaturated = params.kp_v_per_rad * error_rad + state.integral_v + derivative
    limit = params.output_limit_v
    output = min(max(unsaturated, -limit), limit)
    if params.anti_windup == 'back_calculation':
        integral = state.integral_v + dt_s * (params.ki_v_per_rad_s * error_rad
                                              + (output - unsaturated)
                                              / params.tracking_time_constant_s)
    elif output != unsaturated and (unsaturated - output) * error_rad > 0.0:
        integral = state.integral_v
    else:
        integral = state.integral_v + dt_s * params.ki_v_per_rad_s * error_rad
    return PidState(integral, derivative, float(error_rad)), output


def pid_initial_state(output_v: float, error_rad: float, params: PidParams) -> PidState:
    """State whose next update with ``error_rad`` returns ``output_v`` (bumpless transfer)."""
    limit = params.output_limit_v
    output = min(max(float(output_v), -limit), limit)
    return PidState(output - params.kp_v_per_rad * error_rad, 0.0, float(error_rad))


class Pid:
    """PID controller of one axis holding its :class:`PidState`."""

    def __init__(self, params: PidParams | None = None) -> None:
        self.params = params or PidParams()
        self.state = PidState()

    def update(self, error_rad: float, dt_s: float) -> float:
        """Voltage [V] for the error measured at this trigger [rad]."""
        self.state, output = pid_step(self.state, float(error_rad), dt_s, self.params)
        return output

    def reset(self) -> None:
        """Forget the integral and the derivative history."""
        self.state = PidState()

    def initialise(self, output_v: float, error_rad: float = 0.0) -> None:
        """Take over from another controller that last commanded ``output_v`` without a bump."""
        self.state = pid_initial_state(output_v, error_rad, self.params)
