"""The mirror-control block: spot → error geometry, feedforward, predictor, lock handling,
bumpless switching, and the closed loop on the offline rig."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core import motor
from trackerpose_ros.core.direction_predictor import DirectionPredictor
from trackerpose_ros.core.mirror_control import (
    ControllerParams,
    LockState,
    MirrorControl,
    MirrorControlParams,
    feedforward_v,
    pointing_error_rad,
)
from trackerpose_ros.core.motor import MotorParams
from trackerpose_ros.experiments.positioning_summary import rig_run

DT_S = 1e-3
NAN2 = np.array([math.nan, math.nan])
LINEAR_RANGE_M = 0.9e-3          # the PSD chain's linear range (paper Table 2)


def control(name: str = 'pid', **fields) -> MirrorControl:
    return MirrorControl(ControllerParams(control=MirrorControlParams(controller=name, **fields)),
                         DT_S)


def test_pointing_error_is_the_spot_over_twice_the_distance_to_first_order():
    distance_m, el = 3.9, -0.17
    spot = np.array([2e-4, -1.5e-4])
    error = pointing_error_rad(spot, np.array([0.05, el]), distance_m, 1.0)
    expected = np.array([spot[0] / (2 * distance_m * math.cos(el)), spot[1] / (2 * distance_m)])
    np.testing.assert_allclose(error, expected, rtol=1e-3)


def test_feedforward_voltage_holds_the_motor_at_the_rate_and_acceleration():
    m = MotorParams()
    rate, accel = 0.08, 0.5
    # Drive the motor open loop along ω(t) = rate + accel·t with the feedforward voltage.
    x = np.array([0.0, rate, 0.0])
    x[0] = (m.inertia_kg_m2 * accel + m.viscous_friction_nm_s_per_rad * rate) \
        / m.torque_constant_nm_per_a
    for k in range(200):
        x = motor.step(x, feedforward_v(rate + accel * (k + 0.5) * DT_S, accel, m), DT_S, m)
    # Neglecting L di/dt leaves a tiny lag: L/R = 0.1 ms.
    np.testing.assert_allclose(x[1], rate + accel * 0.2, rtol=1e-3)


def test_predictor_tracks_a_quadratic_direction_without_lag_and_extrapolates_it():
    predictor = DirectionPredictor(DT_S, 3e-6, 0.05)
    theta = lambda t: np.array([0.1 + 0.03 * t + 0.5 * 0.02 * t ** 2, -0.2 - 0.05 * t])  # noqa
    for k in range(3000):
        predictor.update(k * DT_S, theta(k * DT_S))
    t_end = 2999 * DT_S
    np.testing.assert_allclose(predictor.state[1], [0.03 + 0.02 * t_end, -0.05], atol=1e-6)
    np.testing.assert_allclose(predictor.predict(t_end + 0.5, 10.0), theta(t_end + 0.5),
                               atol=1e-7)
    np.testing.assert_allclose(predictor.predict(t_end + 5.0, 0.5), theta(t_end + 0.5),
                               atol=1e-7)


def test_a_restarted_predictor_starts_at_its_first_direction_with_the_given_motion():
    predictor = DirectionPredictor(DT_S, 3e-6, 0.3)
    predictor.update(0.0, np.array([0.4, 0.3]))                 # an old, unrelated estimate
    predictor.restart((0.03, -0.05), (0.02, 0.0))
    theta = lambda t: np.array([0.1 + 0.03 * t + 0.5 * 0.02 * t ** 2, -0.2 - 0.05 * t])  # noqa
    for k in range(200):
        predictor.update(1.0 + k * DT_S, theta(k * DT_S))
    # The motion it was restarted with: the prediction is exact from the first sample on.
    np.testing.assert_allclose(predictor.predict(1.0 + 0.199 + 0.3, 1.0), theta(0.499),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize('first, second', [('pid', 'lqr'), ('lqr', 'fuzzy'), ('fuzzy', 'pid'),
                                           ('lqr', 'pid')])
def test_a_switch_hands_over_the_mean_voltage_of_the_last_tenth_of_a_second(first, second):
    """The outputs chatter (here: a spot jumping between two points every trigger); the new
    controller takes over their mean over the last 0.1 s (100 triggers) of lock, not the last
    one, and holds it at zero error."""
    block = control(first, feedforward=False)
    voltages = [block.update(k * DT_S, np.array([4e-6, -2e-6]) * (-1) ** k, np.zeros(2))
                for k in range(300)]
    block.configure(dataclasses.replace(block.params, control=MirrorControlParams(
        controller=second, feedforward=False)))
    after = block.update(300 * DT_S, np.zeros(2), np.zeros(2))
    mean = np.mean(voltages[-100:], axis=0)
    np.testing.assert_allclose(after, mean, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(voltages[-1] - mean) > 1e-4)           # the last voltage is not it


def test_lock_loss_holds_then_reacquires_from_odometry_and_times_the_outage():
    block = control('pid', hold_time_s=0.02, odom_timeout_s=0.1)
    enc = np.array([0.05, -0.17])
    for k in range(50):
        block.update(k * DT_S, np.zeros(2), enc)
    assert block.lock_state == LockState.LOCKED
    block.update(50 * DT_S, NAN2, enc)
    assert block.lock_state == LockState.HOLDING and block.outages == 1
    # The target stood still at the encoder angles: dead reckoning asks for ~zero error.
    np.testing.assert_allclose(block.error_rad, 0.0, atol=1e-9)
    target = np.array([3.0 * math.cos(-0.16) * math.cos(0.051),
                       3.0 * math.cos(-0.16) * math.sin(0.051), 3.0 * math.sin(-0.16)])
    block.set_odometry(0.065, target, np.zeros(3))
    block.update(0.069, NAN2, enc)
    assert block.lock_state == LockState.HOLDING           # 19 ms < hold_time_s
    block.update(0.070, NAN2, enc)
    assert block.lock_state == LockState.REACQUIRING
    np.testing.assert_allclose(block.error_rad, [0.001, 0.01], atol=1e-12)
    block.update(0.2, NAN2, enc)                             # odometry too old: dead reckoning
    np.testing.assert_allclose(block.error_rad, 0.0, atol=1e-9)
    block.update(0.25, np.zeros(2), enc)
    assert block.lock_state == LockState.LOCKED
    assert block.reacquisition_time_s == pytest.approx(0.2)


def test_reacquiring_from_odometry_feeds_forward_the_motion_of_its_prediction():
    block = control('pid', hold_time_s=0.0, odom_timeout_s=0.1)
    enc = np.array([0.05, -0.17])
    for k in range(20):                      # a target at rest: the dead reckoning's rate is 0
        block.update(k * DT_S, np.zeros(2), enc)
    p = 4.0 * np.array([math.cos(-0.17) * math.cos(0.05), math.cos(-0.17) * math.sin(0.05),
                        math.sin(-0.17)])
    v = np.array([0.03, 0.12, 0.04])
    block.set_odometry(0.018, p, v)
    block.update(0.020, NAN2, enc)
    assert block.lock_state == LockState.REACQUIRING
    # The direction of the line p + v t seen from the tracker, 2 ms after the estimate.
    x, y, z = p + v * 0.002
    rho2 = x * x + y * y
    rate_az = (x * v[1] - y * v[0]) / rho2
    rate_el = (v[2] * rho2 - z * (x * v[0] + y * v[1])) / (math.sqrt(rho2) * (rho2 + z * z))
    acceleration_az = -2.0 * rate_az * (x * v[0] + y * v[1]) / rho2
    (w_az, w_el), (a_az, _) = block.motion
    np.testing.assert_allclose([w_az, w_el], [rate_az, rate_el], rtol=1e-6)
    np.testing.assert_allclose(a_az, acceleration_az, rtol=1e-4)


def test_a_stamp_that_does_not_advance_is_rejected():
    block = control()
    block.update(1.0, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match='not after'):
        block.update(1.0, np.zeros(2), np.zeros(2))


def test_reacquisition_uses_the_odometry_two_triggers_old_not_the_newest():
    """Whether the estimate of t_k−1 has arrived when the centroid of t_k comes is a race in a
    live graph; the update of t_k uses the newest estimate stamped t_k−2 or earlier."""
    block = control('pid', hold_time_s=0.0, odom_timeout_s=0.1)
    enc = np.array([0.05, -0.17])
    for k in range(20):
        block.update(k * DT_S, np.zeros(2), enc)
    def at(az, el):
        return 3.0 * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                               math.sin(el)])
    k = 25
    block.set_odometry((k - 2) * DT_S, at(0.051, -0.17), np.zeros(3))   # t_k−2: 1 mrad in az
    block.set_odometry((k - 1) * DT_S, at(0.052, -0.17), np.zeros(3))   # t_k−1: not yet
    block.update(k * DT_S, NAN2, enc)
    assert block.lock_state == LockState.REACQUIRING
    np.testing.assert_allclose(block.error_rad, [0.001, 0.0], atol=1e-12)
    block.update((k + 1) * DT_S, NAN2, enc)                             # now t_k−1 is due
    np.testing.assert_allclose(block.error_rad, [0.002, 0.0], atol=1e-12)


# --- closed loop on the offline rig -----------------------------------------------------------

BLOCKED_S = (1.0, 1.5)           # beam blocked on the default trajectory; the odometry reacquires


def occlusion_spots(name: str, blocked: bool, duration_s: float = 2.1) -> np.ndarray:
    """|spot| [m] per trigger of the occlusion scenario (``BLOCKED_S``, or no block) in closed
    loop with ``name`` on the runner with the fusion stage feeding ``/fusion/odom`` back to the
    controller, as ``trackerpose rig --scenario occlusion --compose`` runs it."""
    windows = f'[{BLOCKED_S[0]}, {BLOCKED_S[1]}]' if blocked else '[]'
    config = apply_set(apply_scenario(load_rig_config(default_config_path()), 'occlusion'),
                       [f'mirror_controller.controller={name}',
                        f'all.occlusion.windows_s={windows}'])
    spot = rig_run(config, duration_s).recording.values('/psd/centroid')[:, :2]
    return np.hypot(spot[:, 0], spot[:, 1])


@pytest.mark.parametrize('name', ['pid', 'lqr', 'fuzzy'])
def test_after_a_relock_from_the_odometry_the_spot_stays_in_the_linear_range_and_settles(name):
    """Before, the predictor's 0.5 s old rate and acceleration took the beam's return as motion:
    the PID's spot ran 2.8 mm off 50 ms after the relock, the LQR's and fuzzy's 0.68 mm."""
    radial = occlusion_spots(name, blocked=True)
    back = round(BLOCKED_S[1] / DT_S)
    assert np.all(np.isnan(radial[round(BLOCKED_S[0] / DT_S):back]))
    # Relocked at the beam's return (from REACQUIRING: the search would start at 2.05 s).
    assert np.all(np.isfinite(radial[back:]))
    assert radial[back:].max() < LINEAR_RANGE_M
    # From there the error closes: never farther out than at the return plus the largest spot
    # of the same controller's run without the occlusion.
    free = occlusion_spots(name, blocked=False)
    assert radial[back:].max() <= radial[back] + free[back:].max()
    # 0.3 s later back at that run's level.
    settled = slice(back + 300, None)
    rms, own = (np.sqrt(np.mean(r[settled] ** 2)) for r in (radial, free))
    assert rms <= 1.5 * own, (rms, own)
