"""The robot's joint-space trajectory: one sinusoid per joint, ramped in smoothly from rest.

    q_i(τ) = c_i + s(τ) A_i sin(2π f_i τ + φ_i)

with the amplitude envelope ``s`` the quintic smoothstep ``s(x) = 10x³ − 15x⁴ + 6x⁵``,
``x = τ / ramp_s`` clipped to ``[0, 1]``. ``s`` has zero first and second derivatives at both ends,
so ``q`` is C² everywhere and the robot starts at rest: for ``τ ≤ 0`` it holds ``q = c`` with
``q̇ = q̈ = 0``. Rates and accelerations are analytic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate

_TWO_PI = 2.0 * math.pi


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class TrajectoryParams:
    """The scenario's joint trajectory (YAML section ``trajectory``).

    Defaults (UR10 on the default ``robot`` base pose): the SMR stays 3.6–4.2 m from the tracker,
    its speed is 0.27 m/s RMS (0.43 m/s at most) over 60 s, and the flange axis stays within 12°
    of the line of sight (a 1.5-inch SMR accepts ±30°). To get that, joints 2–4 share one
    frequency and joint 4 cancels the wrist pitch of joints 2 and 3 (their axes are parallel, so
    the pitch is ``q2 + q3 + q4``: ``A4 e^{iφ4} = −(A2 e^{iφ2} + A3 e^{iφ3})``), and joint 5 follows
    joint 1 to keep the flange turned towards the tracker; joint 6 spins the IMU about the flange
    axis at its own frequency.
    """

    q_center_rad: tuple[float, ...] = param(
        (0.04, -1.31, 0.91, 0.22, 1.56, 0.0), 'joint angles the motion oscillates about', 'rad',
        low=-_TWO_PI, high=_TWO_PI, length=6)
    q_amplitude_rad: tuple[float, ...] = param(
        (0.4, 0.35, 0.45, 0.44, 0.32, 0.8), 'oscillation amplitude per joint', 'rad',
        low=0.0, high=math.pi, length=6)
    frequency_hz: tuple[float, ...] = param(
        (0.1, 0.15, 0.15, 0.15, 0.1, 0.23), 'oscillation frequency per joint', 'Hz',
        low=0.0, high=5.0, length=6)
    phase_rad: tuple[float, ...] = param(
        (0.0, 0.0, 2.0, -1.949, 0.0, 0.0), 'oscillation phase per joint', 'rad',
        low=-_TWO_PI, high=_TWO_PI, length=6)
    ramp_s: float = param(3.0, 'duration of the smooth amplitude ramp-in (0: none)', 's',
                          low=0.0, high=600.0)

    def __post_init__(self) -> None:
        validate(self)


def joint_range_rad(params: TrajectoryParams) -> tuple[np.ndarray, np.ndarray]:
    """The least and greatest angle [rad] of each joint over a run (6,) each: center ± amplitude
    for a moving joint (the sine reaches both once the ramp is done), center to
    ``center + amplitude · sin(phase)`` for one at zero frequency."""
    center, amplitude, omega, phase = _arrays(params)
    held = amplitude * np.sin(phase)
    moving = omega > 0.0
    return (np.where(moving, center - amplitude, center + np.minimum(held, 0.0)),
            np.where(moving, center + amplitude, center + np.maximum(held, 0.0)))


def amplitude_envelope(tau_s: np.ndarray, ramp_s: float) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """Quintic smoothstep ``s`` and its first two time derivatives at ``tau_s``."""
    tau = np.asarray(tau_s, dtype=float)
    if ramp_s == 0.0:
        return np.ones_like(tau), np.zeros_like(tau), np.zeros_like(tau)
    x = np.minimum(np.maximum(tau / ramp_s, 0.0), 1.0)
    x2 = x * x
    s = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    ds = 30.0 * x2 * (1.0 - x) ** 2 / ramp_s
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / ramp_s ** 2
    return s, ds, dds


def joint_trajectory(params: TrajectoryParams, tau_s: float | np.ndarray) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:
    """Joint angles, rates and accelerations at scenario time ``tau_s``.

    Parameters
    ----------
    params : TrajectoryParams
        The trajectory.
    tau_s : float or array of shape (n,)
        Scenario time [s].

    Returns
    -------
    q_rad, qd_radps, qdd_radps2 : ndarray
        Shape ``(6,)`` for a scalar ``tau_s``, ``(n, 6)`` for an array.
    """
    tau = np.asarray(tau_s, dtype=float)[..., None]
    s, ds, dds = amplitude_envelope(tau, params.ramp_s)
    center, amplitude, omega, phase = _arrays(params)
    angle = omega * tau + phase
    wave, dwave = amplitude * np.sin(angle), amplitude * omega * np.cos(angle)
    ddwave = -omega * omega * wave
    return (center + s * wave, ds * wave + s * dwave,
            dds * wave + 2.0 * ds * dwave + s * ddwave)


@lru_cache(maxsize=16)
def _arrays(params: TrajectoryParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centre, amplitude, angular frequency and phase as arrays (built once per params)."""
    return (np.array(params.q_center_rad), np.array(params.q_amplitude_rad),
            _TWO_PI * np.array(params.frequency_hz), np.array(params.phase_rad))
