"""Fuzzy PD tracking controller of one head axis with explicit overshoot-suppression rules.

Zero-order Sugeno controller. Inputs, normalised and clipped to [−1, 1]: the error
``E = e / e_s`` and its filtered rate ``R = ė / ė_s``. Each has five triangular membership
functions NB, NS, ZE, PS, PB centred at −1, −0.5, 0, 0.5, 1 (adjacent ones cross at 0.5, so the
memberships of an input sum to 1). Rule ``(E is A_i) and (R is A_j) → u = c_ij`` with the product
as ``and``; the output is ``u_s · Σ w_ij c_ij`` (the weights sum to 1). The base table
``c_ij = clip(E_i + R_j, −1, 1)`` is the linear PD ``u = u_s (e/e_s + ė/ė_s)`` (``k_p = u_s/e_s``,
``k_d = u_s/ė_s``) away from the corners, where it saturates.

Overshoot suppression (the paper's fuzzy controller overshot 2400 %, §6.3 and Fig. 15):
when the error is small and closing fast the drive is reversed harder than the PD would —
``E = PS, R = NS → NS`` (base ZE) and ``E = PS, R = NB → NB`` (base NS), and the mirror images
``E = NS, R = PS → PS``, ``E = NS, R = PB → PB``: the beam brakes before it reaches the target.
The rules touch only the closing quadrants (``E·R < 0``) and leave the cells at ``E = ZE``
alone, so near zero the controller is the plain PD (the bilinear correction is ``2 |E R|``
in size).

Defaults, tuned on the model of :mod:`trackerpose_ros.core.head_model` (closed loop with the rig's
timing, steps of 2 µrad to 1 mrad, a target at 0.15 rad/s and 0.5 rad/s²): ``e_s = 150 µrad``
(1.2 mm of spot at 4 m, beyond the ±0.9 mm linear range), ``k_p = 1500 V/rad`` and
``k_d = 9 V·s/rad``, so ``u_s = 0.225 V`` and ``ė_s = 25 mrad/s``. The linear core is a PD with
crossover ≈ 310 rad/s and a zero at 170 rad/s (phase margin 43°, gain margin 15 dB): stiff for
tracking — at a constant target rate ``ω_t`` it lags by ``(k_e + R b / k_t) ω_t / k_p`` (no
integral), 5.4 µrad at 0.15 rad/s — but underdamped for tiny steps (≈ 35 % for 2 µrad, ≈ 26 %
for 20 µrad). From about 40 µrad on the rate input saturates and the rules take over: 40 µrad
overshoots 15 % with the plain table and 5 % with the suppression rules, the 0.5 mm step
(62.5 µrad, E ≈ 0.42) 9 % and 1 %. The drive is bounded by ``u_s``: a steady load torque above
``k_t u_s / R ≈ 1.3 mN·m`` cannot be held, and a large error closes at most at ``ė_s``.
On a handover (:meth:`FuzzyPd.initialise`) the difference between the previous controller's
voltage and the fuzzy output is carried as a bias that fades with ``handover_time_constant_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import ArrayLike

from trackerpose_ros.core.params import check_control_step, param, validate

CENTRES = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
"""Centres of NB, NS, ZE, PS, PB on the normalised universe."""

_WIDTH = 0.5


def membership(x: ArrayLike) -> np.ndarray:
    """Memberships of NB…PB of inputs ``x`` (any shape, clipped to [−1, 1]): ``x.shape + (5,)``."""
    xc = np.clip(np.asarray(x, dtype=float), -1.0, 1.0)[..., None]
    return np.clip(1.0 - np.abs(xc - CENTRES) / _WIDTH, 0.0, 1.0)


def rule_table(overshoot_suppression: bool = True) -> np.ndarray:
    """Rule consequents ``c[i, j]`` for error set ``i`` and rate set ``j`` (both ordered NB…PB)."""
    table = np.clip(CENTRES[:, None] + CENTRES[None, :], -1.0, 1.0)
    if overshoot_suppression:
        nb, ns, ps = 0, 1, 3
        for (i, j), value in {(ps, ns): -0.5, (ps, nb): -1.0}.items():
            table[i, j] = value
            table[4 - i, 4 - j] = -value
    return table


def fuzzy_surface(error_norm: ArrayLike, rate_norm: ArrayLike, table: np.ndarray) -> np.ndarray:
    """Normalised output in [−1, 1] for normalised error and rate (broadcast together)."""
    mu_e = membership(error_norm)
    mu_r = membership(rate_norm)
    return np.einsum('...i,ij,...j->...', mu_e, table, mu_r)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class FuzzyParams:
    """Scaling of the fuzzy PD; defaults tuned as in the module docstring."""

    error_scale_rad: float = param(1.5e-4, 'error of normalised value 1 (e_s)', 'rad',
                                   low=1e-9, high=1.0)
    rate_scale_radps: float = param(0.025, 'error rate of normalised value 1 (ė_s)', 'rad/s',
                                    low=1e-9, high=100.0)
    output_scale_v: float = param(0.225, 'voltage of normalised output 1 (u_s)', 'V',
                                  low=1e-6, high=1000.0)
    derivative_time_constant_s: float = param(1.0e-4, 'error-rate filter time constant', 's',
                                              low=0.0, high=10.0)
    overshoot_suppression: bool = param(True, 'apply the overshoot-suppression rules')
    handover_time_constant_s: float = param(0.05, 'fade time of the bias taken over from the '
                                            'previous controller', 's', low=1e-6, high=100.0)
    # DC-max 26 S nominal voltage (motor.MotorParams.voltage_limit_v).
    output_limit_v: float = param(24.0, 'output saturation |u|', 'V', low=1e-3, high=1000.0)

    def __post_init__(self) -> None:
        validate(self)


class FuzzyState(NamedTuple):
    """Filtered error rate [rad/s], last error [rad] (NaN: none yet), handover bias [V]."""

    rate_radps: float = 0.0
    previous_error_rad: float = math.nan
    bias_v: float = 0.0


def fuzzy_step(state: FuzzyState, error_rad: float, dt_s: float, params: FuzzyParams,
               table: np.ndarray) -> tuple[FuzzyState, float]:
    """One fuzzy-PD update; returns the new state and the saturated voltage [V]."""
    check_control_step(error_rad, dt_s)
    previous = error_rad if math.isnan(state.previous_error_rad) else state.previous_error_rad
    tf = params.derivative_time_constant_s
    rate = (tf * state.rate_radps + (error_rad - previous)) / (tf + dt_s)
    drive = params.output_scale_v * float(fuzzy_surface(error_rad / params.error_scale_rad,
                                                        rate / params.rate_scale_radps, table))
    limit = params.output_limit_v
    output = min(max(drive + state.bias_v, -limit), limit)
    bias = state.bias_v * math.exp(-dt_s / params.handover_time_constant_s)
    return FuzzyState(rate, float(error_rad), bias), output


class FuzzyPd:
    """Fuzzy PD controller of one axis holding its :class:`FuzzyState`."""

    def __init__(self, params: FuzzyParams | None = None) -> None:
        self.params = params or FuzzyParams()
        self.table = rule_table(self.params.overshoot_suppression)
        self.state = FuzzyState()

    def update(self, error_rad: float, dt_s: float) -> float:
        """Voltage [V] for the error measured at this trigger [rad]."""
        self.state, output = fuzzy_step(self.state, float(error_rad), dt_s, self.params,
                                        self.table)
        return output

    def reset(self) -> None:
        """Forget the rate history and any handover bias."""
        self.state = FuzzyState()

    def initialise(self, output_v: float, error_rad: float = 0.0) -> None:
        """Take over from a controller that last commanded ``output_v``: the next update with
        ``error_rad`` returns ``output_v``, and the difference fades out."""
        limit = self.params.output_limit_v
        output = min(max(float(output_v), -limit), limit)
        drive = self.params.output_scale_v * float(fuzzy_surface(
            error_rad / self.params.error_scale_rad, 0.0, self.table))
        self.state = FuzzyState(0.0, float(error_rad), output - drive)
