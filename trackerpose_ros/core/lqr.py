"""LQR tracking controller of one head axis: designed on the loop's model, observer, integral.

Design model: :func:`trackerpose_ros.core.head_model.axis_model` with the integral, state
``z = [i, ω, θ, σ]`` — current [A], speed [rad/s], angle relative to the target [rad]
(``θ = −e``) and ``σ = Σ dt θ`` [rad·s] — on the rig's timing (the command of trigger ``k``
drives the motor over ``[t_k, t_{k+1}]``). ``design_delay_triggers = 1`` designs for a command one
trigger late instead: the state ``d`` (the voltage being applied) joins before ``σ`` with no weight
of its own, as it is the previous input, which ``R`` already penalises. The cost is
``Σ zᵀ Q z + R u²`` with ``Q = diag(q_current, q_speed, q_angle, [0,] q_integral)``.

Preset ``'paper'``: ``Q = diag(1000, 100, 10, 1)`` on the 4-state servo model ``[θ, ω, i, σ]`` in
SI units, ``R = 0.1`` (paper §4.2). The paper's LQR diverged (§6.3, Fig. 13); designed here on
the model of the loop it is stable by construction (``E`` inside the unit circle; see the
tests). In SI units it weights speed far more than angle and hardly the integral, so it is a slow
follower: it settles a step (0.4 % overshoot), but lags a target accelerating at 0.5 rad/s² by
≈ 2 mm of spot at 4 m, and its slowest closed-loop pole (≈ 30 s) leaves a constant-rate lag for
a long time.

Preset ``'default'``, in Bryson's terms (``q = 1/x_max²``, ``r = 1/u_max²``):
``θ_max = 0.58 mrad``, ``ω_max = 22 mrad/s``, ``σ_max = 0.1 mrad·s``, ``u_max = 1 V``, current
unweighted; observer ``σ_a = 1.4 rad/s²`` against ``σ_y = 0.2 µrad``. Tuned in closed loop on the
model (grid search over the four weights and ``σ_a``): the tracking error of a target at
0.15 rad/s and 0.5 rad/s² was minimised subject to the 0.5 mm step at 4 m overshooting ≤ 8.5 %
and settling (2 %) in ≤ 45 ms, peak sensitivity ≤ 2. Result: the step overshoots 6 % and settles
in 35 ms; the acceleration lag is ≈ 17 µrad per 0.5 rad/s² (≈ 0.14 mm of spot at 4 m); zero
steady-state error at constant rate. The overshoot is the price of that (two integrators in the
loop: the step error has zero net area), and it is sensitive to the loop gain — 20 % less inertia
than modelled gives ≈ 21 % — and to timing: a command one trigger late leaves the loop stable but
poorly damped (≈ 70 %); ``design_delay_triggers = 1`` is the design for that case.

Observer: the PSD measures only ``θ``; current and speed are estimated by a steady-state Kalman
filter (current-estimate form: the update uses the error of the same trigger) on the design model
without ``σ`` — ``[i, ω, θ]``, or ``[i, ω, θ, d]`` where ``d`` is known exactly, being the last
command — with a white angular-acceleration disturbance (target manoeuvre or load torque) and the
PSD angle noise.
The head encoder speed is not used: the controller needs only the PSD error, so it works the same
whether or not the node subscribes to the head joint states. The integral ``σ`` integrates the
measured angle itself (conditional integration while the output saturates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr
from scipy.linalg import solve_discrete_are

from trackerpose_ros.core.head_model import axis_model
from trackerpose_ros.core.motor import MotorParams
from trackerpose_ros.core.params import check_control_step, check_shape, param, validate


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
         N: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete-time LQR, like ``control.dlqr``: minimise ``Σ xᵀQx + uᵀRu + 2xᵀNu``.

    Parameters
    ----------
    A, B : array
        ``n×n`` and ``n×m`` of ``x[k+1] = A x[k] + B u[k]``.
    Q, R : array
        ``n×n`` state and ``m×m`` input weights (``R`` may be a scalar when ``m = 1``).
    N : array, optional
        ``n×m`` cross weight.

    Returns
    -------
    K : ndarray
        ``m×n`` gain of ``u = −K x``.
    S : ndarray
        Solution of the discrete algebraic Riccati equation.
    E : ndarray
        Closed-loop eigenvalues, the eigenvalues of ``A − B K``.
    """
    a = check_shape('A', A, (-1, -1))
    n = a.shape[0]
    a = check_shape('A', A, (n, n))
    b = check_shape('B', np.atleast_2d(np.asarray(B, dtype=float).T).T, (n, -1))
    m = b.shape[1]
    q = check_shape('Q', Q, (n, n))
    r = check_shape('R', np.atleast_2d(R), (m, m))
    nn = np.zeros((n, m)) if N is None else check_shape('N', N, (n, m))
    s = solve_discrete_are(a, b, q, r, s=nn)
    k = np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a + nn.T)
    return k, s, np.linalg.eigvals(a - b @ k)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class LqrParams:
    """Weights of the LQR cost (SI units, error in rad) and the observer's noise model."""

    q_angle: float = param(3.0e6, 'weight on the relative angle θ', '1/rad^2', low=0.0,
                           high=1e20)
    q_speed: float = param(2.0e3, 'weight on the speed ω', 's^2/rad^2', low=0.0, high=1e20)
    q_current: float = param(0.0, 'weight on the motor current i', '1/A^2', low=0.0, high=1e20)
    q_integral: float = param(1.0e8, 'weight on the angle integral σ', '1/(rad*s)^2',
                              low=1e-12, high=1e20)
    r_voltage: float = param(1.0, 'weight on the voltage u', '1/V^2', low=1e-12, high=1e20)
    # PSD resolution ≈ 1.5 µm (Hamamatsu S1880, DESIGN.md §2) over 2 L at L = 4 m.
    measurement_noise_rad: float = param(2.0e-7, 'observer: PSD angle noise σ_y', 'rad',
                                         low=1e-12, high=1.0)
    process_noise_radps2: float = param(1.4, 'observer: white angular-acceleration σ_a',
                                        'rad/s^2', low=1e-9, high=1e6)
    design_delay_triggers: int = param(0, 'extra triggers of command delay in the design model '
                                       '(0: the rig, the command of trigger k drives the motor '
                                       'over [t_k, t_k+1])', low=0, high=1)
    # DC-max 26 S nominal voltage (motor.MotorParams.voltage_limit_v).
    output_limit_v: float = param(24.0, 'output saturation |u|', 'V', low=1e-3, high=1000.0)

    def __post_init__(self) -> None:
        validate(self)


LQR_PRESETS: dict[str, LqrParams] = {
    'default': LqrParams(),
    'paper': LqrParams(q_angle=1000.0, q_speed=100.0, q_current=10.0, q_integral=1.0,
                       r_voltage=0.1),
}


def lqr_preset(name: str) -> LqrParams:
    """The named weighting (``'default'`` or ``'paper'``)."""
    if name not in LQR_PRESETS:
        raise ValueError(f'unknown LQR preset {name!r}; known: {", ".join(LQR_PRESETS)}')
    return LQR_PRESETS[name]


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class LqrDesign:
    """Gains of one axis at the trigger period ``dt_s``; ``n`` = 3 + design delay states."""

    dt_s: float
    gain: np.ndarray                  # K (n+1,): u = −K [i, ω, θ, (d,) σ]
    riccati: np.ndarray               # S of the design model
    state_feedback_eigenvalues: np.ndarray   # eig(A − B K), design model
    observer_gain: np.ndarray         # L (n,): filtered estimate of [i, ω, θ, (d)]
    observer_eigenvalues: np.ndarray  # eig((I − L C) A) of the model without σ


def design_lqr(params: LqrParams, motor_params: MotorParams, dt_s: float) -> LqrDesign:
    """LQR gain on the integral-augmented model and the steady-state Kalman gain."""
    delay = params.design_delay_triggers == 1
    a, b, _ = axis_model(motor_params, dt_s, include_delay=delay, include_integral=True)
    weights = [params.q_current, params.q_speed, params.q_angle] + [0.0] * delay
    k, s, e = dlqr(a, b, np.diag(weights + [params.q_integral]),
                   np.array([[params.r_voltage]]))
    a_o, _, c_o = axis_model(motor_params, dt_s, include_delay=delay)
    n = a_o.shape[0]
    g = np.zeros((n, 1))
    g[1:3, 0] = [dt_s, 0.5 * dt_s ** 2]
    g *= params.process_noise_radps2
    r_meas = np.array([[params.measurement_noise_rad ** 2]])
    p = solve_discrete_are(a_o.T, c_o.T, g @ g.T, r_meas)
    gain_l = (p @ c_o.T / (c_o @ p @ c_o.T + r_meas))[:, 0]
    observer = (np.eye(n) - np.outer(gain_l, c_o[0])) @ a_o
    return LqrDesign(dt_s=float(dt_s), gain=k[0], riccati=s, state_feedback_eigenvalues=e,
                     observer_gain=gain_l, observer_eigenvalues=np.linalg.eigvals(observer))


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class LqrState:
    """Controller memory: estimate of ``[i, ω, θ, (d)]``, integral σ [rad·s], last command [V]."""

    estimate: np.ndarray
    integral_rad_s: float
    last_command_v: float


class LqrController:
    """LQR + observer + integral for one axis; ``update(error_rad, dt_s) -> voltage_v``.

    Parameters
    ----------
    params : LqrParams
        Weights, design delay and observer noise (e.g. ``lqr_preset('paper')``).
    motor_params : MotorParams
        The axis motor the design model is built from.
    dt_s : float
        Design (trigger) period [s]. An update with another ``dt_s`` (a missed trigger) predicts
        with the model of that period and keeps the gains.
    """

    def __init__(self, params: LqrParams | None = None, motor_params: MotorParams | None = None,
                 dt_s: float = 1.0e-3) -> None:
        self.params = params or LqrParams()
        self.motor_params = motor_params or MotorParams()
        self.design = design_lqr(self.params, self.motor_params, dt_s)
        self._delay = self.params.design_delay_triggers == 1
        self._a, self._b, self._c = axis_model(self.motor_params, dt_s, include_delay=self._delay)
        self.reset()

    def reset(self) -> None:
        """Zero estimate, integral and last command."""
        self.state = LqrState(np.zeros(self._a.shape[0]), 0.0, 0.0)

    def _model(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        if abs(dt_s - self.design.dt_s) <= 1e-9 * self.design.dt_s:
            return self._a, self._b
        a, b, _ = axis_model(self.motor_params, dt_s, include_delay=self._delay)
        return a, b

    def update(self, error_rad: float, dt_s: float) -> float:
        """Voltage [V] for the error measured at this trigger [rad]."""
        check_control_step(error_rad, dt_s)
        a, b = self._model(dt_s)
        y = -float(error_rad)
        predicted = a @ self.state.estimate + b[:, 0] * self.state.last_command_v
        estimate = predicted + self.design.observer_gain * (y - predicted[2])
        gain = self.design.gain
        unsaturated = -float(gain[:-1] @ estimate + gain[-1] * self.state.integral_rad_s)
        limit = self.params.output_limit_v
        output = min(max(unsaturated, -limit), limit)
        integral = self.state.integral_rad_s
        if output == unsaturated or (unsaturated - output) * gain[-1] * y > 0.0:
            integral += dt_s * y
        self.state = LqrState(estimate, integral, output)
        return output

    def initialise(self, output_v: float, error_rad: float = 0.0) -> None:
        """Take over from another controller that last commanded ``output_v`` without a bump.

        The estimate is set to the observer's fixed point for the held voltage and error, and the
        integral so that the next update with ``error_rad`` returns ``output_v``: in steady
        tracking (constant voltage, constant error) the handover is exact.
        """
        limit = self.params.output_limit_v
        u0 = min(max(float(output_v), -limit), limit)
        y = -float(error_rad)
        gain_l = self.design.observer_gain
        n = gain_l.size
        correction = np.eye(n) - np.outer(gain_l, self._c[0])
        estimate = np.linalg.solve(np.eye(n) - correction @ self._a,
                                   correction @ self._b[:, 0] * u0 + gain_l * y)
        gain = self.design.gain
        integral = -(u0 + float(gain[:-1] @ estimate)) / gain[-1]
        self.state = LqrState(estimate, integral, u0)

    def compensator(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The unsaturated controller as ``ξ[k+1] = A ξ[k] + B e[k]``, ``u[k] = C ξ[k] + D e[k]``.

        Input the pointing error [rad], output the voltage [V]; state ``ξ[k] = [x̂[k−1], σ[k],
        u[k−1]]`` (estimate after the previous update, integral, last command). For loop analysis
        (margins, closed-loop eigenvalues).
        """
        gain_l, gain = self.design.observer_gain, self.design.gain
        n = gain_l.size
        m = np.eye(n) - np.outer(gain_l, self._c[0])
        k_x, k_s = gain[:-1], gain[-1]
        # x̂[k] = M A x̂[k−1] + M B u[k−1] + L y[k], y = −e; u[k] = −K_x x̂[k] − K_σ σ[k].
        estimate = np.hstack([m @ self._a, np.zeros((n, 1)), (m @ self._b[:, 0])[:, None]])
        c = -k_x @ estimate
        c[n] -= k_s
        d = float(k_x @ gain_l)
        a = np.vstack([estimate, np.eye(1, n + 2, n), c[None, :]])
        b = np.concatenate([-gain_l, [-self.design.dt_s], [d]])[:, None]
        return a, b, c[None, :], np.array([[d]])
