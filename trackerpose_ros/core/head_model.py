"""Per-axis design model of the tracking loop and a closed-loop simulation of one axis.

The loop of one head axis, timed as the rig runs it (``sim/rig.py``, DESIGN.md §1): the PSD
centroid of trigger ``k`` measures the pointing error ``e[k] = θ_target[k] − θ[k]``; the voltage
the controller computes from it is applied from trigger ``k + 1`` on — it drives the motor over
``[t_k, t_{k+1}]`` (zero-order hold), so the first sample that sees it is that of trigger
``k + 1``. A command that arrives one trigger late (a realtime run under load) adds a whole
period: ``include_delay`` models that extra trigger as a state. The plant is the DC motor of
:mod:`trackerpose_ros.core.motor` (state ``[i, ω, θ]``, input voltage).

Design model (:func:`axis_model`), discretised exactly (ZOH) at the trigger period ``dt``. It is
written in tracking coordinates: ``θ`` is the pointing angle *relative to the target*, so a
controller measures ``y = θ = −e``. The states, in this order:

========  =======  ==============================================================
``i``     A        motor current
``ω``     rad/s    axis speed (relative to the target's angular rate)
``θ``     rad      pointing angle relative to the target (``−e``)
``d``     V        with ``include_delay``: the voltage the motor sees during the period, the
                   command of the trigger before (``d[k+1] = u[k]``)
``σ``     rad·s    with ``include_integral``: the integral of ``θ``
                   (``σ[k+1] = σ[k] + dt·θ[k]``)
========  =======  ==============================================================

A target moving at constant angular rate ``ω_t`` enters the relative model as a constant input
disturbance (the back-EMF ``k_e ω_t`` the drive has to supply); the integral state is what removes
its steady-state error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.linalg import expm

from trackerpose_ros.core import motor
from trackerpose_ros.core.motor import MotorParams
from trackerpose_ros.core.params import check_shape


def zero_order_hold(a_c: np.ndarray, b_c: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``(Ad, Bd)`` of ``ẋ = A x + B u`` over ``dt_s``.

    The blocks of ``expm([[A, B], [0, 0]] · dt)``, computed as scipy.signal's
    ``cont2discrete(..., method='zoh')`` does, without importing scipy.signal (~0.4 s of a
    controller node's start-up).
    """
    n, m = b_c.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = a_c
    augmented[:n, n:] = b_c
    exponential = expm(dt_s * augmented)
    return exponential[:n, :n], exponential[:n, n:]


def axis_model(motor_params: MotorParams, dt_s: float, include_delay: bool = False,
               include_integral: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete design model ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k]`` of one axis.

    Parameters
    ----------
    motor_params : MotorParams
        The axis motor.
    dt_s : float
        Trigger period (the controller's sampling period) [s].
    include_delay : bool
        Append one extra trigger of command delay as the state ``d`` (False: the rig's timing).
    include_integral : bool
        Append the integral ``σ`` of the relative angle.

    Returns
    -------
    A, B, C : ndarray
        ``n×n``, ``n×1``, ``1×n`` with the state order of the module docstring; ``y = θ``.
    """
    if not dt_s > 0.0:
        raise ValueError(f'dt_s [s] must be positive, got {dt_s!r}')
    a_c, b_c, _ = motor.continuous_state_space(motor_params)
    c_c = np.array([[0.0, 0.0, 1.0]])
    a, b = zero_order_hold(a_c, b_c, dt_s)
    c = c_c
    if include_delay:
        a = np.block([[a, b], [np.zeros((1, 4))]])
        b = np.array([[0.0], [0.0], [0.0], [1.0]])
        c = np.hstack([c, [[0.0]]])
    if include_integral:
        n = a.shape[0]
        a = np.block([[a, np.zeros((n, 1))], [dt_s * c, np.ones((1, 1))]])
        b = np.vstack([b, [[0.0]]])
        c = np.hstack([c, [[0.0]]])
    return a, b, c


class Controller(Protocol):
    """What :func:`simulate_axis` needs from a tracking controller."""

    def update(self, error_rad: float, dt_s: float) -> float:
        """Voltage command [V] for the pointing error measured at this trigger [rad]."""


@dataclass(frozen=True)
class AxisResponse:
    """Closed-loop record of one axis, one row per trigger ``k`` (all arrays of length ``n``)."""

    t_s: np.ndarray            # trigger instants (scenario time) [s]
    target_rad: np.ndarray     # target angle θ_target[k] [rad]
    angle_rad: np.ndarray      # axis angle θ[k] [rad]
    error_rad: np.ndarray      # true pointing error θ_target − θ [rad]
    command_v: np.ndarray      # controller output at k [V]
    current_a: np.ndarray      # motor current i[k] [A]
    speed_radps: np.ndarray    # axis speed ω[k] [rad/s]


def simulate_axis(controller: Controller, motor_params: MotorParams, target_rad: np.ndarray,
                  dt_s: float, *, delay_triggers: int = 0, initial_state: np.ndarray | None = None,
                  initial_voltage_v: float = 0.0, load_torque_nm: np.ndarray | None = None,
                  measurement_noise_rad: np.ndarray | None = None) -> AxisResponse:
    """Run one axis in closed loop with the rig's timing and voltage saturation.

    At trigger ``k`` the controller receives the measured error ``e[k] + noise[k]``; its output
    ``u[k]`` drives the motor (saturated by :func:`motor.step`) over ``[t_{k+d}, t_{k+d+1}]``
    with ``d = delay_triggers`` (0: the rig, ``sim/rig.py``). Before the first command takes
    effect the motor sees ``initial_voltage_v``.

    Parameters
    ----------
    controller : object with ``update(error_rad, dt_s) -> voltage_v``
        Any of the tracking controllers, already initialised.
    motor_params : MotorParams
        The axis motor.
    target_rad : (n,) array
        Target angle at each trigger [rad].
    dt_s : float
        Trigger period [s].
    delay_triggers : int
        Extra triggers of command delay (a late command).
    initial_state : (3,) array, optional
        Motor state ``[i, ω, θ]`` at trigger 0; default at rest at angle 0.
    initial_voltage_v : float
        Voltage applied until the first command takes effect (the commands before the record).
    load_torque_nm : (n,) array, optional
        Disturbance torque at the axis, held over each period [N·m].
    measurement_noise_rad : (n,) array, optional
        Noise added to the error the controller sees [rad].
    """
    if delay_triggers < 0:
        raise ValueError(f'delay_triggers must be ≥ 0, got {delay_triggers!r}')
    target = check_shape('target_rad', target_rad, (-1,))
    n = target.size
    load = np.zeros(n) if load_torque_nm is None else check_shape('load_torque_nm',
                                                                  load_torque_nm, (n,))
    noise = np.zeros(n) if measurement_noise_rad is None else check_shape(
        'measurement_noise_rad', measurement_noise_rad, (n,))
    x = np.zeros(3) if initial_state is None else check_shape('initial_state', initial_state,
                                                              (3,))
    states = np.empty((n, 3))
    command = np.empty(n)
    for k in range(n):
        states[k] = x
        command[k] = controller.update(float(target[k] - x[2] + noise[k]), dt_s)
        applied = command[k - delay_triggers] if k >= delay_triggers else initial_voltage_v
        x = motor.step(x, applied, dt_s, motor_params, float(load[k]))
    return AxisResponse(t_s=np.arange(n) * dt_s, target_rad=target, angle_rad=states[:, 2],
                        error_rad=target - states[:, 2], command_v=command,
                        current_a=states[:, 0], speed_radps=states[:, 1])
