"""DC motor driving one tracker-head axis (DESIGN.md §2, "Tracker head").

Continuous model, referred to the axis (gear ratio ``N``; the motor turns ``N`` times the axis):

    J ω̇ = N k_t i − b ω − τ_load        (ω: axis speed [rad/s], J: inertia at the axis)
    L di/dt = u − R i − N k_e ω          (u: terminal voltage [V], i: current [A])
    θ̇ = ω                                (θ: axis angle [rad])

State ``x = [i, ω, θ]``, input ``u`` (voltage), disturbance ``τ_load`` (torque at the axis).
The discrete step is the exact zero-order-hold solution (matrix exponential), so a step response
matches the analytic solution to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_shape, param, validate


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class MotorParams:
    """One axis: Maxon DC-max 26 S motor (the paper's choice) driving the head directly."""

    # Maxon DC-max 26 S, one public winding (catalogue data sheet): k_t = 52.2 mN·m/A, R = 9.08 Ω.
    torque_constant_nm_per_a: float = param(0.0522, 'motor torque constant k_t', 'N*m/A',
                                            low=1e-4, high=10.0)
    # In SI units the back-EMF constant equals the torque constant (energy balance).
    back_emf_v_s_per_rad: float = param(0.0522, 'motor back-EMF constant k_e', 'V*s/rad',
                                        low=1e-4, high=10.0)
    resistance_ohm: float = param(9.08, 'terminal resistance R', 'ohm', low=1e-3, high=1e4)
    # Same data sheet family: terminal inductance of the order of 1 mH for this winding.
    inductance_h: float = param(0.97e-3, 'terminal inductance L', 'H', low=1e-7, high=10.0)
    # Rotor (≈1.3e-6 kg·m²) plus mirror and mount (assumed, direct drive): total at the axis.
    inertia_kg_m2: float = param(2.0e-4, 'total inertia at the axis J', 'kg*m^2',
                                 low=1e-9, high=10.0)
    viscous_friction_nm_s_per_rad: float = param(1.0e-5, 'viscous friction b at the axis',
                                                 'N*m*s/rad', low=0.0, high=10.0)
    gear_ratio: float = param(1.0, 'motor turns per axis turn N (1 = direct drive)', '',
                              low=1.0, high=1000.0)
    # DC-max 26 S nominal voltage 24 V: the amplifier saturates at the supply.
    voltage_limit_v: float = param(24.0, 'amplifier output limit |u|', 'V', low=0.1, high=1000.0)

    def __post_init__(self) -> None:
        validate(self)


def continuous_state_space(params: MotorParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(A, B, E)`` of ``ẋ = A x + B u + E τ_load`` with ``x = [i, ω, θ]``."""
    n = params.gear_ratio
    a = np.array([
        [-params.resistance_ohm / params.inductance_h,
         -n * params.back_emf_v_s_per_rad / params.inductance_h, 0.0],
        [n * params.torque_constant_nm_per_a / params.inertia_kg_m2,
         -params.viscous_friction_nm_s_per_rad / params.inertia_kg_m2, 0.0],
        [0.0, 1.0, 0.0],
    ])
    b = np.array([[1.0 / params.inductance_h], [0.0], [0.0]])
    e = np.array([[0.0], [-1.0 / params.inertia_kg_m2], [0.0]])
    return a, b, e


@lru_cache(maxsize=32)
def discrete_state_space(params: MotorParams, dt_s: float) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """Exact zero-order-hold discretisation ``x[k+1] = Ad x[k] + Bd u[k] + Ed τ[k]``."""
    # Imported here: scipy.linalg adds ~0.2 s to the start-up of every sensor node, which
    # imports the head's model (core.devices) but never steps a motor.
    from scipy.linalg import expm

    a, b, e = continuous_state_space(params)
    m = np.zeros((5, 5))
    m[:3, :3] = a
    m[:3, 3:4] = b
    m[:3, 4:5] = e
    md = expm(m * dt_s)
    return md[:3, :3], md[:3, 3:4], md[:3, 4:5]


@lru_cache(maxsize=32)
def discrete_rows(params: MotorParams, dt_s: float) -> tuple[tuple[float, ...], ...]:
    """The rows ``(Ad[r, 0], Ad[r, 1], Ad[r, 2], Bd[r], Ed[r])`` of :func:`discrete_state_space`
    as Python floats, for the per-trigger step on three numbers (:func:`step_scalar`)."""
    ad, bd, ed = discrete_state_space(params, dt_s)
    return tuple(tuple(row) for row in np.hstack([ad, bd, ed]).tolist())


def saturate_voltage(u_v: float, params: MotorParams) -> float:
    """Clip a commanded voltage to the amplifier limit."""
    limit = params.voltage_limit_v
    return min(max(float(u_v), -limit), limit)


def step_scalar(current_a: float, speed_radps: float, angle_rad: float, u_v: float,
                rows: tuple[tuple[float, ...], ...], load_torque_nm: float = 0.0
                ) -> tuple[float, float, float]:
    """:func:`step` on Python floats with the rows of :func:`discrete_rows` (``u_v`` already
    saturated): the head's per-trigger path, where numpy's call overhead would dominate."""
    current, speed, angle = (r[0] * current_a + r[1] * speed_radps + r[2] * angle_rad
                             + r[3] * u_v + r[4] * load_torque_nm for r in rows)
    return current, speed, angle


def step(x: np.ndarray, u_v: float, dt_s: float, params: MotorParams,
         load_torque_nm: float = 0.0) -> np.ndarray:
    """Advance the axis state ``[i, ω, θ]`` by ``dt_s`` with the voltage held (saturated)."""
    x = check_shape('x', x, (3,))
    ad, bd, ed = discrete_state_space(params, float(dt_s))
    u = saturate_voltage(u_v, params)
    return ad @ x + bd[:, 0] * u + ed[:, 0] * load_torque_nm


class MotorAxis:
    """One head axis: holds the state ``[current_a, speed_radps, angle_rad]``."""

    def __init__(self, params: MotorParams, angle_rad: float = 0.0) -> None:
        self.params = params
        self.state = np.array([0.0, 0.0, float(angle_rad)])

    def step(self, u_v: float, dt_s: float, load_torque_nm: float = 0.0) -> np.ndarray:
        self.state = step(self.state, u_v, dt_s, self.params, load_torque_nm)
        return self.state

    @property
    def current_a(self) -> float:
        return float(self.state[0])

    @property
    def speed_radps(self) -> float:
        return float(self.state[1])

    @property
    def angle_rad(self) -> float:
        return float(self.state[2])
