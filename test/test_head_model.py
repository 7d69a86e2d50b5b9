"""Per-axis design model and closed-loop simulation: against the exact ZOH and a hand derivation."""

import numpy as np
import pytest

from trackerpose_ros.core import motor
from trackerpose_ros.core.head_model import axis_model, simulate_axis, zero_order_hold
from trackerpose_ros.core.motor import MotorParams

DT = 1.0e-3


def _transfer(a, b, c, z):
    return (c @ np.linalg.solve(z * np.eye(a.shape[0]) - a, b))[0, 0]


def test_plain_model_equals_the_motor_blocks_exact_zoh():
    params = MotorParams()
    a, b, c = axis_model(params, DT, include_delay=False)
    ad, bd, _ = motor.discrete_state_space(params, DT)
    np.testing.assert_allclose(a, ad, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(b, bd, rtol=1e-10, atol=1e-16)
    np.testing.assert_array_equal(c, [[0.0, 0.0, 1.0]])


@pytest.mark.parametrize('seed', range(5))
def test_zero_order_hold_equals_scipys_cont2discrete(seed):
    from scipy.signal import cont2discrete

    rng = np.random.default_rng(seed)
    a_c, b_c = rng.normal(size=(4, 4)) * 300.0, rng.normal(size=(4, 2))
    ad, bd = zero_order_hold(a_c, b_c, DT)
    expected_a, expected_b, *_ = cont2discrete((a_c, b_c, np.eye(4), np.zeros((4, 2))), DT,
                                               method='zoh')
    np.testing.assert_allclose(ad, expected_a, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(bd, expected_b, rtol=1e-14, atol=1e-18)


def test_discrete_eigenvalues_are_exponentials_of_the_continuous_ones():
    params = MotorParams()
    a_c, _, _ = motor.continuous_state_space(params)
    expected = np.exp(np.linalg.eigvals(a_c) * DT)
    a, _, _ = axis_model(params, DT, include_delay=True, include_integral=True)
    got = np.sort_complex(np.linalg.eigvals(a))
    np.testing.assert_allclose(got, np.sort_complex(np.r_[expected, 0.0, 1.0]), atol=1e-9)


@pytest.mark.parametrize('z', [np.exp(0.3j), np.exp(2.5j), 0.5 + 0.2j, 1.7 - 0.4j])
def test_delay_state_multiplies_the_transfer_function_by_one_over_z(z):
    # Hand derivation: d[k+1] = u[k] and x[k+1] = A x[k] + B d[k] give X = (zI − A)⁻¹ B D and
    # D = U / z, so the delayed model's transfer function is z⁻¹ C (zI − A)⁻¹ B.
    params = MotorParams()
    a, b, c = axis_model(params, DT, include_delay=False)
    ad, bd, cd = axis_model(params, DT, include_delay=True)
    np.testing.assert_allclose(_transfer(ad, bd, cd, z), _transfer(a, b, c, z) / z, rtol=1e-10)


def test_delayed_model_reproduces_the_motor_driven_one_trigger_late():
    params = MotorParams()
    rng = np.random.default_rng(3)
    u = rng.uniform(-2.0, 2.0, 50)
    a, b, c = axis_model(params, DT, include_delay=True)
    z = np.zeros(4)
    x = np.zeros(3)
    applied = 0.0
    for k in range(u.size):
        np.testing.assert_allclose(c @ z, [x[2]], rtol=1e-9, atol=1e-15)
        z = a @ z + b[:, 0] * u[k]
        x = motor.step(x, applied, DT, params)
        applied = u[k]


def test_integral_state_sums_dt_times_the_angle():
    params = MotorParams()
    a, b, _ = axis_model(params, DT, include_delay=True, include_integral=True)
    z = np.zeros(5)
    angles = []
    for k in range(40):
        angles.append(z[2])
        np.testing.assert_allclose(z[4], DT * sum(angles[:-1]), rtol=1e-12, atol=1e-20)
        z = a @ z + b[:, 0] * (1.0 if k < 20 else -1.0)


def test_integral_without_delay_has_four_states_in_documented_order():
    a, b, c = axis_model(MotorParams(), DT, include_delay=False, include_integral=True)
    assert a.shape == (4, 4) and b.shape == (4, 1) and c.shape == (1, 4)
    np.testing.assert_array_equal(a[3], [0.0, 0.0, DT, 1.0])


def test_model_rejects_a_nonpositive_period():
    with pytest.raises(ValueError, match='dt_s'):
        axis_model(MotorParams(), 0.0)


class _Script:
    """Replays fixed voltages and records the errors it was shown."""

    def __init__(self, voltages):
        self.voltages = list(voltages)
        self.seen = []

    def update(self, error_rad, dt_s):
        self.seen.append(error_rad)
        return self.voltages[len(self.seen) - 1]


@pytest.mark.parametrize('delay', [0, 1])
def test_simulation_applies_each_command_over_the_following_period(delay):
    # The rig: the command of trigger k drives the motor over [t_k, t_k+1]; a late command
    # (delay_triggers = 1) over [t_k+1, t_k+2].
    params = MotorParams()
    script = _Script([1.0] + [0.0] * 9)
    response = simulate_axis(script, params, np.zeros(10), DT, delay_triggers=delay)
    assert np.all(response.angle_rad[:1 + delay] == 0.0)
    ad, bd, _ = motor.discrete_state_space(params, DT)
    x = bd[:, 0] * 1.0
    k = 1 + delay
    np.testing.assert_allclose([response.current_a[k], response.speed_radps[k],
                                response.angle_rad[k]], x, rtol=1e-12)
    np.testing.assert_allclose(response.angle_rad[k + 1], (ad @ x)[2], rtol=1e-12)


def test_simulation_holds_the_initial_voltage_until_the_first_late_command():
    params = MotorParams()
    response = simulate_axis(_Script([0.0] * 4), params, np.zeros(4), DT, delay_triggers=2,
                             initial_voltage_v=1.0)
    x = np.zeros(3)
    for _ in range(2):
        x = motor.step(x, 1.0, DT, params)
    np.testing.assert_allclose(response.angle_rad[2], x[2], rtol=1e-12)
    np.testing.assert_allclose(response.angle_rad[3], motor.step(x, 0.0, DT, params)[2],
                               rtol=1e-12)


def test_simulation_feeds_target_minus_angle_plus_noise_and_saturates():
    params = MotorParams()
    target = np.linspace(0.0, 1e-3, 6)
    noise = np.array([1e-6, -1e-6, 0.0, 2e-6, 0.0, 0.0])
    script = _Script([100.0] * 6)
    response = simulate_axis(script, params, target, DT, measurement_noise_rad=noise)
    np.testing.assert_allclose(script.seen, response.error_rad + noise, rtol=0, atol=1e-18)
    np.testing.assert_allclose(response.error_rad, target - response.angle_rad, atol=1e-18)
    # 100 V commanded, the 24 V limit applied: the motor moves as under 24 V.
    x = np.zeros(3)
    for _ in range(5):
        x = motor.step(x, params.voltage_limit_v, DT, params)
    np.testing.assert_allclose(response.angle_rad[5], x[2], rtol=1e-12)


def test_simulation_load_torque_decelerates_the_axis_like_the_motor_block():
    params = MotorParams()
    torque = np.full(5, 1e-3)
    response = simulate_axis(_Script([0.0] * 5), params, np.zeros(5), DT, load_torque_nm=torque)
    x = np.zeros(3)
    for _ in range(4):
        x = motor.step(x, 0.0, DT, params, 1e-3)
    np.testing.assert_allclose(response.speed_radps[4], x[1], rtol=1e-12)
    # Early on the current is negligible: ω ≈ −τ t / J.
    np.testing.assert_allclose(response.speed_radps[1], -1e-3 * DT / params.inertia_kg_m2,
                               rtol=0.05)
