"""Error-state EKF: closed forms, Van Loan, gating, output Jacobians, and Monte-Carlo runs of a
simulated flange (SMR + IMU on a moving robot, tracker, encoders) against ground truth."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are
from scipy.spatial.transform import Rotation
from scipy.stats import chi2, multivariate_normal

from trackerpose_ros.core.ekf import (
    DIM_DX,
    ENCODER_QUANTUM_RAD,
    EkfParams,
    ErrorStateEkf,
    chi2_gate,
    discrete_error_model,
    nees,
    process_noise_psd,
    smr_output,
    state_error,
    strapdown,
)
from trackerpose_ros.core.fusion_history import FusionHistory
from trackerpose_ros.core.spherical import cartesian_to_spherical, spherical_to_cartesian

G_MPS2 = np.array([0.0, 0.0, -9.80665])
T0_NS = 1_000_000_000
LEVER_M = (0.02, -0.03, 0.08)
PARAMS = EkfParams(lever_arm_m=LEVER_M)

# ---- a test robot: smooth random maps from 6 joint angles (not the rig's kinematics) ----------
_R = np.random.default_rng(20240601)
_A = _R.normal(0.0, 0.08, (3, 6))
_B = _R.normal(0.0, 0.02, (3, 4))
_C = _R.normal(0.0, 1.0, (4, 6))
_P0 = np.array([4.0, 1.5, 0.8])            # SMR ~4.4 m from the tracker
_BIAS0 = (4e-4, -3e-4, 2e-4)               # nominal-FK bias: 0.2–1 mm, smooth in q
_BIAS_A = _R.normal(0.0, 2e-4, (3, 4))
_BIAS_G = _R.normal(0.0, 1.5, (4, 6))
_ATT = _R.normal(0.0, 0.4, (3, 6))         # flange ZYX angles, linear in q
_ATT0 = np.array([0.5, 0.1, -0.2])
_Q0 = _R.uniform(-1.0, 1.0, 6)
_QA = _R.uniform(0.2, 0.4, 6)              # joint amplitudes [rad]
_QW = 2 * np.pi * _R.uniform(0.2, 0.6, 6)  # joint angular frequencies [rad/s]
_QP = _R.uniform(0.0, 2 * np.pi, 6)


def _true_point(q):
    return _P0 + _A @ q + _B @ np.sin(_C @ q), _A + (_B * np.cos(_C @ q)) @ _C


@dataclasses.dataclass(frozen=True)
class SimRobot:
    """The test robot's nominal kinematics: FK bias ``offset + A sin(G q)``, and a flange
    rotation off by ``orientation_error_rad``."""

    orientation_error_rad: tuple = (1e-3, -5e-4, 8e-4)
    bias_offset_m: tuple = _BIAS0

    def fk_bias(self, q):
        return np.asarray(self.bias_offset_m) + np.sin(q @ _BIAS_G.T) @ _BIAS_A.T

    def fk(self, q):
        """``fk(q) -> (SMR point, ∂/∂q, rotation of smr in tracker)`` (nominal: biased)."""
        p, jac = _true_point(q)
        rot = (Rotation.from_euler('ZYX', _ATT0 + _ATT @ q)
               * Rotation.from_rotvec(self.orientation_error_rad)
               * Rotation.from_quat(PARAMS.imu_to_smr_xyzw))  # the simulated imu_link is ZYX
        return (p + self.fk_bias(q), jac + (_BIAS_A * np.cos(_BIAS_G @ q)) @ _BIAS_G,
                rot.as_matrix())


def prior_robot(rng, params):
    """A robot whose initial FK bias and attitude error are drawn from the filter's prior."""
    offset = rng.normal(0.0, params.initial_fk_bias_sigma_m, 3) - np.sin(_BIAS_G @ _Q0) @ _BIAS_A.T
    return SimRobot(tuple(rng.normal(0.0, params.initial_attitude_sigma_rad, 3)), tuple(offset))


@dataclasses.dataclass
class Flight:
    """Ground truth and measurements on the 1 kHz trigger grid (IMU every 2nd, encoders 4th)."""

    stamps: np.ndarray
    p_smr: np.ndarray
    v_smr: np.ndarray
    truth_x: np.ndarray
    specific_force: np.ndarray
    angular_rate: np.ndarray
    tracker: np.ndarray
    joints: np.ndarray


def simulate(rng, duration_s, params, robot):
    """SMR and IMU on the test robot with the filter's noise model (densities, random walks)."""
    n = round(duration_s * 1000) + 1
    t = np.arange(n)[:, None] * 1e-3
    q = _Q0 + _QA * np.sin(_QW * t + _QP)
    qd = _QA * _QW * np.cos(_QW * t + _QP)
    qdd = -_QA * _QW ** 2 * np.sin(_QW * t + _QP)
    u, ud, udd = q @ _C.T, qd @ _C.T, qdd @ _C.T
    p = _P0 + q @ _A.T + np.sin(u) @ _B.T
    v = qd @ _A.T + (np.cos(u) * ud) @ _B.T
    a = qdd @ _A.T + (np.cos(u) * udd - np.sin(u) * ud ** 2) @ _B.T
    fk_bias = robot.fk_bias(q)
    # Flange attitude R = Rz(a1) Ry(a2) Rx(a3): ω = Σ ȧ_i (partial rotation) e_i, and α from it.
    ang, angd, angdd = _ATT0 + q @ _ATT.T, qd @ _ATT.T, qdd @ _ATT.T
    rot = Rotation.from_euler('ZYX', ang)
    e = np.eye(3)
    w1 = angd[:, :1] * e[2]
    w2 = Rotation.from_euler('Z', ang[:, :1]).apply(angd[:, 1:2] * e[1])
    w3 = Rotation.from_euler('ZY', ang[:, :2]).apply(angd[:, 2:3] * e[0])
    omega = w1 + w2 + w3
    alpha = (angdd[:, :1] * e[2] + Rotation.from_euler('Z', ang[:, :1]).apply(angdd[:, 1:2] * e[1])
             + np.cross(w1, w2) + Rotation.from_euler('ZY', ang[:, :2]).apply(angdd[:, 2:3] * e[0])
             + np.cross(w1 + w2, w3))
    lever_t = rot.apply(np.asarray(params.lever_arm_m))
    p_imu = p - lever_t
    v_imu = v - np.cross(omega, lever_t)
    a_imu = a - np.cross(alpha, lever_t) - np.cross(omega, np.cross(omega, lever_t))
    dt_imu = 1.0 / params.imu_rate_hz
    walk = math.sqrt(1e-3)
    b_a = rng.normal(0.0, params.initial_accel_bias_sigma_mps2, 3) + np.cumsum(
        rng.normal(0.0, params.accel_bias_random_walk_mps3_per_sqrt_hz * walk, (n, 3)), axis=0)
    b_g = rng.normal(0.0, params.initial_gyro_bias_sigma_radps, 3) + np.cumsum(
        rng.normal(0.0, params.gyro_bias_random_walk_radps2_per_sqrt_hz * walk, (n, 3)), axis=0)
    force = rot.inv().apply(a_imu - G_MPS2) + b_a + rng.normal(
        0.0, params.accel_noise_density_mps2_per_sqrt_hz / math.sqrt(dt_imu), (n, 3))
    rate = rot.inv().apply(omega) + b_g + rng.normal(
        0.0, params.gyro_noise_density_radps_per_sqrt_hz / math.sqrt(dt_imu), (n, 3))
    spherical = np.array([cartesian_to_spherical(pk) for pk in p]) + rng.normal(size=(n, 3)) * [
        params.tracker_sigma_range_m, params.tracker_sigma_azimuth_rad,
        params.tracker_sigma_elevation_rad]
    tracker = np.array([spherical_to_cartesian(*s) for s in spherical])
    joints = np.round(q / ENCODER_QUANTUM_RAD) * ENCODER_QUANTUM_RAD
    truth_x = np.hstack([p_imu, v_imu, rot.as_quat(), b_a, b_g, fk_bias])
    return Flight(T0_NS + np.arange(n) * 1_000_000, p, v, truth_x, force, rate, tracker, joints)


def fuse(flight, params, fk, dropout_s=None, nees_every=20):
    """Feed a flight on time through FusionHistory; outputs and ``(k, x, P)`` samples."""
    hist = FusionHistory(ErrorStateEkf(params, fk), origin_ns=T0_NS)
    outputs, states = [], []
    for k, stamp in enumerate(flight.stamps.tolist()):
        if k % 2 == 0:
            outputs += hist.add_imu(stamp, flight.specific_force[k], flight.angular_rate[k],
                                    stamp)
        if k % 4 == 0:
            outputs += hist.add_encoders(stamp, flight.joints[k], stamp)
        point = flight.tracker[k]
        if dropout_s is not None and dropout_s[0] <= k * 1e-3 < dropout_s[1]:
            point = None
        outputs += hist.add_tracker(stamp, point, stamp)
        if k % nees_every == 0 and hist.time_ns == stamp:
            states.append((k, hist.ekf.x.copy(), hist.ekf.P.copy()))
    return outputs, states, hist


def output_errors(flight, outputs):
    k = (np.array([o.stamp_ns for o in outputs]) - T0_NS) // 1_000_000
    pos = np.array([o.position_m for o in outputs]) - flight.p_smr[k]
    vel = np.array([o.velocity_mps for o in outputs]) - flight.v_smr[k]
    return k, pos, vel


def _random_state(rng):
    x = np.zeros(19)
    x[0:3] = [4.0, 1.0, 0.5]
    x[3:6] = rng.normal(0.0, 0.2, 3)
    x[6:10] = Rotation.random(random_state=rng.integers(1000)).as_quat()
    x[10:13] = rng.normal(0.0, 0.05, 3)
    x[13:16] = rng.normal(0.0, 0.01, 3)
    x[16:19] = rng.normal(0.0, 5e-4, 3)
    return x


def _boxplus(x, dx):
    out = x.copy()
    out[0:6] += dx[0:6]
    out[6:10] = (Rotation.from_rotvec(dx[6:9]) * Rotation.from_quat(x[6:10])).as_quat()
    out[10:] += dx[9:]
    return out


# ---- discretisation --------------------------------------------------------------------------
@pytest.mark.parametrize('dt_s', [1e-3, 0.05])
@pytest.mark.parametrize('imu', [True, False])
def test_transition_and_process_noise_match_van_loan(dt_s, imu):
    rng = np.random.default_rng(11)
    params = EkfParams(gyro_bias_random_walk_radps2_per_sqrt_hz=1e-3,
                       accel_bias_random_walk_mps3_per_sqrt_hz=1e-2)
    x = _random_state(rng)
    u = np.concatenate((rng.normal(0.0, 3.0, 3) + [0, 0, 9.8], rng.normal(0.0, 1.0, 3)))
    _, F = strapdown(x, u if imu else None, dt_s, G_MPS2)
    qc = process_noise_psd(params, imu)
    # The continuous error model written out independently.
    rot = Rotation.from_quat(x[6:10]).as_matrix()
    F_ref = np.zeros((18, 18))
    F_ref[0:3, 3:6] = np.eye(3)
    if imu:
        a_t = rot @ (u[:3] - x[10:13])
        F_ref[3:6, 6:9] = -np.cross(np.eye(3), a_t)  # −[R a_b]× (rows e_i × v make [v]×)
        F_ref[3:6, 9:12] = -rot
        F_ref[6:9, 12:15] = -rot
    np.testing.assert_allclose(F, F_ref, atol=1e-12)
    # Van Loan (1978): expm([[-F, Qc], [0, Fᵀ]] dt) = [[., Φ⁻¹ Qd], [0, Φᵀ]], on the state scaled
    # by D (a similarity transform) so that expm's normwise accuracy reaches the tiny blocks.
    d = np.sqrt(np.where(qc > 0.0, qc * dt_s, qc[3] * dt_s ** 3))
    m = np.zeros((36, 36))
    m[:18, :18] = -F_ref * d[None, :] / d[:, None]
    m[:18, 18:] = np.diag(qc / d ** 2)
    m[18:, 18:] = -m[:18, :18].T
    em = expm(m * dt_s)
    phi_scaled = em[18:, 18:].T
    phi_ref = phi_scaled * d[:, None] / d[None, :]
    qd_ref = (phi_scaled @ em[:18, 18:]) * np.outer(d, d)
    phi, qd = discrete_error_model(F, qc, dt_s)
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-12, atol=1e-14)
    scale = np.sqrt(np.outer(np.diag(qd_ref), np.diag(qd_ref)))
    np.testing.assert_allclose(qd / scale, qd_ref / scale, atol=1e-12)


def test_transition_matches_numerical_jacobian_of_strapdown():
    rng = np.random.default_rng(5)
    x = _random_state(rng)
    u = np.array([0.4, -1.1, 9.9, 0.6, -0.3, 0.9])
    dt_s = 1e-3
    x_next, F = strapdown(x, u, dt_s, G_MPS2)
    phi, _ = discrete_error_model(F, np.zeros(18), dt_s)
    eps = 1e-5
    numeric = np.empty((18, 18))
    for j in range(18):
        dx = np.zeros(18)
        dx[j] = eps
        numeric[:, j] = state_error(strapdown(_boxplus(x, dx), u, dt_s, G_MPS2)[0], x_next) / eps
    # Φ holds R and a_b over the step; the true step turns them by ω dt ≈ 1e-3 rad. Block by
    # block (their scales span dt to dt³): agreement to 2e-3 of the block, or rounding.
    for rows in range(0, 18, 3):
        for cols in range(0, 18, 3):
            block = np.s_[rows:rows + 3, cols:cols + 3]
            np.testing.assert_allclose(phi[block], numeric[block],
                                       atol=2e-3 * np.abs(numeric[block]).max() + 1e-10)


def test_strapdown_matches_closed_form_of_constant_spin():
    omega_z, f_b = 1.0, np.array([0.5, 0.0, 9.80665])
    dt_s, n = 1e-3, 1000
    x = np.zeros(19)
    x[9] = 1.0
    u = np.concatenate((f_b, [0.0, 0.0, omega_z]))
    for _ in range(n):
        x, _ = strapdown(x, u, dt_s, G_MPS2)
    t = n * dt_s
    # a(t) = Rz(ωt) f_b + g = 0.5 (cos ωt, sin ωt, 0): integrate twice in closed form.
    c, s = math.cos(omega_z * t), math.sin(omega_z * t)
    v_ref = 0.5 / omega_z * np.array([s, 1.0 - c, 0.0])
    p_ref = 0.5 / omega_z ** 2 * np.array([1.0 - c, omega_z * t - s, 0.0])
    np.testing.assert_allclose(x[3:6], v_ref, atol=2e-7)
    np.testing.assert_allclose(x[0:3], p_ref, atol=2e-7)
    np.testing.assert_allclose(x[6:10], Rotation.from_rotvec([0, 0, omega_z * t]).as_quat(),
                               atol=1e-12)


# ---- the linear case -------------------------------------------------------------------------
def test_linear_case_matches_textbook_kalman_filter_and_dare_gain():
    """Static attitude, zero lever arm, known biases: each axis is the 1-D constant-velocity
    (white-acceleration) filter with position measurements."""
    sigma_m, q_accel, dt_s = 10e-6, 1e-4 ** 2, 1e-3
    params = EkfParams(accel_noise_density_mps2_per_sqrt_hz=math.sqrt(q_accel),
                       gyro_noise_density_radps_per_sqrt_hz=1e-12,
                       accel_bias_random_walk_mps3_per_sqrt_hz=0.0,
                       gyro_bias_random_walk_radps2_per_sqrt_hz=0.0,
                       fk_bias_random_walk_m_per_sqrt_s=0.0, lever_arm_m=(0.0, 0.0, 0.0),
                       tracker_sigma_override_m=sigma_m, gate_probability=1.0 - 1e-12)
    ekf = ErrorStateEkf(params, fk=None)
    ekf.initialize(np.array([4.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]),
                   np.eye(3) * (1e-4) ** 2)
    P0 = np.zeros((18, 18))
    P0[0:6, 0:6] = np.diag([1e-8] * 3 + [1e-4] * 3)
    ekf.P = P0.copy()
    # Textbook 2-state filter for the x axis.
    F = np.array([[1.0, dt_s], [0.0, 1.0]])
    Q = q_accel * np.array([[dt_s ** 3 / 3, dt_s ** 2 / 2], [dt_s ** 2 / 2, dt_s]])
    H = np.array([[1.0, 0.0]])
    xk, Pk = np.array([4.0, 0.0]), np.diag([1e-8, 1e-4])
    rng = np.random.default_rng(2)
    u = np.array([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0])
    for k in range(3000):
        z = np.array([4.0 + 0.02 * k * dt_s, 0.0, 0.0]) + rng.normal(0.0, sigma_m, 3)
        ekf.predict(dt_s, u)
        ekf.update_tracker(z)
        xk, Pk = F @ xk, F @ Pk @ F.T + Q
        gain = Pk @ H.T / (H @ Pk @ H.T + sigma_m ** 2)
        xk = xk + (gain * (z[0] - xk[0])).ravel()
        Pk = (np.eye(2) - gain @ H) @ Pk
    np.testing.assert_allclose([ekf.x[0], ekf.x[3]], xk, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ekf.P[np.ix_([0, 3], [0, 3])], Pk, rtol=1e-7)
    p_ss = solve_discrete_are(F.T, H.T, Q, np.array([[sigma_m ** 2]]))
    gain_ss = (p_ss @ H.T / (H @ p_ss @ H.T + sigma_m ** 2)).ravel()
    np.testing.assert_allclose(ekf.K[[0, 3], 0], gain_ss, rtol=1e-6)


# ---- gating and outputs ----------------------------------------------------------------------
def test_gate_threshold_matches_two_dof_closed_form():
    for probability in (0.9, 0.99, 0.9999):
        np.testing.assert_allclose(chi2_gate(probability, 2), -2.0 * math.log(1.0 - probability),
                                   rtol=1e-10)


def test_gate_threshold_is_the_chi2_quantile_in_every_dimension():
    for dim in range(1, 7):
        for probability in (0.9, 0.99, 0.9999):
            np.testing.assert_allclose(chi2_gate(probability, dim), chi2.ppf(probability, dim),
                                       rtol=1e-13)


def test_gate_rejects_an_outlier_and_leaves_the_state_alone():
    params = EkfParams(lever_arm_m=(0.0, 0.0, 0.0))
    ekf = ErrorStateEkf(params, fk=None)
    point = np.array([4.0, 1.0, 0.5])
    ekf.initialize(point, np.array([0.0, 0.0, 0.0, 1.0]), ekf.tracker_covariance(point))
    u = np.array([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0])
    for _ in range(200):
        ekf.predict(1e-3, u)
        assert ekf.update_tracker(point)
    x_before, P_before = ekf.get_state()
    assert not ekf.update_tracker(point + [1e-3, 0.0, 0.0])
    assert ekf.nis > chi2_gate(params.gate_probability, 3)
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, P_before)
    assert ekf.update_tracker(point + [2e-6, 0.0, 0.0])


def test_generic_update_matches_the_tracker_update_and_reports_the_likelihood():
    params = PARAMS
    point = np.array([4.0, 1.0, 0.5])
    filters = [ErrorStateEkf(params, fk=None) for _ in range(2)]
    for ekf in filters:
        ekf.initialize(point, np.array([0.0, 0.0, 0.6, 0.8]), np.eye(3) * 1e-8)
        ekf.predict(1e-3, np.array([0.1, -0.2, 9.9, 0.3, 0.2, -0.1]))
    z = point + [2e-5, -1e-5, 3e-5]
    R = filters[0].tracker_covariance(z)
    filters[0].update_tracker(z, R)

    def jacobian(x):
        lever_t = Rotation.from_quat(x[6:10]).apply(params.lever_arm_m)
        H = np.zeros((3, 18))
        H[:, 0:3] = np.eye(3)
        H[:, 6:9] = -np.cross(np.eye(3), lever_t)  # −[R r]× (rows e_i × v make [v]×)
        return H
    filters[1].update(z, jacobian, lambda x: x[:3] + Rotation.from_quat(x[6:10]).apply(
        params.lever_arm_m), R)
    np.testing.assert_allclose(filters[1].x, filters[0].x, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(filters[1].P, filters[0].P, rtol=1e-10, atol=1e-24)
    np.testing.assert_allclose(filters[0].log_likelihood,
                               multivariate_normal(np.zeros(3), filters[0].S).logpdf(
                                   filters[0].y), rtol=1e-12)


def test_smr_output_covariance_matches_numerical_jacobian():
    rng = np.random.default_rng(9)
    params = EkfParams(lever_arm_m=LEVER_M, imu_to_smr_xyzw=(0.0, 0.0, 0.6, 0.8))
    x = _random_state(rng)
    rate = np.array([0.3, -0.8, 0.5])
    sigmas = np.repeat([1e-5, 1e-4, 1e-3, 1e-3, 1e-3, 1e-4], 3)
    P = np.diag(sigmas ** 2)
    ekf = ErrorStateEkf(params, fk=None)
    ekf.set_state(x, P)
    out = ekf.smr_estimate(7, rate)
    lever, q_imu_smr = np.asarray(params.lever_arm_m), np.asarray(params.imu_to_smr_xyzw)

    def output_vector(xs, rate_b):
        o = smr_output(xs, P, rate_b, 7, lever, q_imu_smr, 0.0)
        rot = Rotation.from_quat(o.orientation_xyzw) * Rotation.from_quat(
            out.orientation_xyzw).inv()
        return np.concatenate((o.position_m, rot.as_rotvec(), o.velocity_mps,
                               o.angular_velocity_radps))
    base = output_vector(x, rate)
    jac = np.empty((12, 18))
    for j in range(18):
        dx = np.zeros(18)
        dx[j] = 1e-7
        jac[:, j] = (output_vector(_boxplus(x, dx), rate) - base) / 1e-7
    jac_rate = np.column_stack([(output_vector(x, rate + 1e-7 * e) - base) / 1e-7
                                for e in np.eye(3)])
    var_rate = params.gyro_noise_density_radps_per_sqrt_hz ** 2 * params.imu_rate_hz
    cov = jac @ P @ jac.T + var_rate * jac_rate @ jac_rate.T
    reported = np.zeros((12, 12))
    reported[:6, :6], reported[6:, 6:] = out.pose_covariance, out.twist_covariance
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    block = np.kron(np.eye(2), np.ones((6, 6))) > 0  # Odometry carries the two 6×6 blocks
    np.testing.assert_allclose(reported[block] / scale[block], cov[block] / scale[block],
                               atol=1e-5)
    expected_q = (Rotation.from_quat(x[6:10]) * Rotation.from_quat([0, 0, 0.6, 0.8])).as_quat()
    np.testing.assert_allclose(np.abs(out.orientation_xyzw @ expected_q), 1.0, rtol=1e-12)
    assert out.stamp_ns == 7


# ---- Monte-Carlo runs on the simulated flange ------------------------------------------------
def test_nees_average_within_95_percent_chi_square_bounds():
    """Truth drawn from the filter's prior and noise model. The FK bias is a smooth function of
    the joints, which the filter's random walk covers conservatively: the 15-D NEES without it
    must sit inside the bounds, the full 18-D NEES must not exceed its upper bound (not
    overconfident), the SMR position NEES inside its bounds."""
    runs, duration_s = 8, 0.8
    params = PARAMS
    checkpoints: dict[int, list[tuple[float, float]]] = {}
    position_nees = []
    for run in range(runs):
        rng = np.random.default_rng(100 + run)
        robot = prior_robot(rng, params)
        flight = simulate(rng, duration_s, params, robot)
        outputs, samples, _ = fuse(flight, params, robot.fk, nees_every=10)
        for k, x, P in samples:
            err = state_error(flight.truth_x[k], x)
            checkpoints.setdefault(k, []).append(
                (err[:15] @ np.linalg.solve(P[:15, :15], err[:15]), nees(flight.truth_x[k], x, P)))
        k, pos, _ = output_errors(flight, outputs)
        position_nees += [e @ np.linalg.solve(o.pose_covariance[:3, :3], e)
                          for e, o, kk in zip(pos, outputs, k, strict=True) if kk % 10 == 0]
    per_time = np.array([np.mean(v, axis=0) for v in checkpoints.values() if len(v) == runs])
    assert len(per_time) >= 75
    low15, high15 = chi2.ppf([0.025, 0.975], runs * 15) / runs
    assert low15 <= per_time[:, 0].mean() <= high15
    assert np.mean((per_time[:, 0] >= low15) & (per_time[:, 0] <= high15)) >= 0.7
    assert per_time[:, 1].mean() <= chi2.ppf(0.975, runs * DIM_DX) / runs
    low3, high3 = chi2.ppf([0.025, 0.975], 3 * runs) / runs  # samples within a run correlate
    assert low3 <= np.mean(position_nees) <= high3


@pytest.fixture(scope='module')
def dropout_run():
    params = PARAMS
    robot = SimRobot()
    flight = simulate(np.random.default_rng(7), 2.5, params, robot)
    outputs, _, hist = fuse(flight, params, robot.fk, dropout_s=(1.6, 2.1))
    return flight, outputs, hist


def test_position_rmse_well_below_30um_and_velocity_beats_differentiated_points(dropout_run):
    flight, outputs, _ = dropout_run
    k, pos, vel = output_errors(flight, outputs)
    locked = (k >= 500) & (k < 1600)
    rmse_m = math.sqrt(np.mean(np.sum(pos[locked] ** 2, axis=1)))
    assert rmse_m < 10e-6
    differentiated = np.diff(flight.tracker, axis=0) / 1e-3
    truth_mid = 0.5 * (flight.v_smr[1:] + flight.v_smr[:-1])
    rmse_diff = math.sqrt(np.mean(np.sum((differentiated - truth_mid)[500:1600] ** 2, axis=1)))
    rmse_vel = math.sqrt(np.mean(np.sum(vel[locked] ** 2, axis=1)))
    assert rmse_vel < rmse_diff / 10.0


def test_half_second_dropout_error_stays_below_1mm_and_recovers(dropout_run):
    flight, outputs, hist = dropout_run
    k, pos, _ = output_errors(flight, outputs)
    error = np.linalg.norm(pos, axis=1)
    during = (k >= 1600) & (k < 2100)
    assert during.sum() == 500  # the output keeps the tracker rate through the dropout
    assert error[during].max() < 1e-3
    assert error[k >= 2200].max() < 30e-6  # locked accuracy again within 100 ms of relock
    # Gate 0.9999 over 2000 consistent points: 0.2 rejections expected, none forced.
    assert hist.stats.sensors['tracker'].rejected <= 2
    assert hist.stats.sensors['tracker'].forced == 0


# ---- parameters and packaging ----------------------------------------------------------------
def test_params_reject_bad_values_naming_the_field():
    with pytest.raises(ValueError, match='gate_probability'):
        EkfParams(gate_probability=1.5)
    with pytest.raises(ValueError, match='imu_to_smr_xyzw must be a unit quaternion'):
        EkfParams(imu_to_smr_xyzw=(0.0, 0.0, 0.8, 0.8))
    with pytest.raises(ValueError, match='sync_mode'):
        EkfParams(sync_mode='late')
