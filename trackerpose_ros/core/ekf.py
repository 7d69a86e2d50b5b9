"""Error-state EKF of the flange: tracker point, IMU and joint encoders (issue 4, part 1).

Design
------
*Filter.* An error-state (multiplicative) EKF with a filterpy-shaped interface: ``x``, ``P``,
``predict(dt_s, u)``, ``update(z, HJacobian, Hx, R)``, ``x_prior``/``P_prior``,
``x_post``/``P_post``, innovation ``y``, ``S``, ``SI``, ``K``, ``log_likelihood``, ``nis``.

*Nominal state* ``x`` (19 values, SI units, ``tracker`` frame unless stated):

=========  ======  ==========================================================================
slice      name    meaning
=========  ======  ==========================================================================
0:3        p       position of the IMU origin (``imu_link``) [m]
3:6        v       velocity of the IMU origin [m/s]
6:10       q       orientation of ``imu_link`` in ``tracker``, scalar-last ``[x, y, z, w]``
10:13      b_a     accelerometer bias, ``imu_link`` [m/s²]
13:16      b_g     gyroscope bias, ``imu_link`` [rad/s]
16:19      b_fk    bias of the nominal forward kinematics: FK point − true SMR centre [m]
=========  ======  ==========================================================================

*Error state* ``δx`` (18, the space of ``P``): ``[δp, δv, δθ, δb_a, δb_g, δb_fk]`` with the
attitude error a small rotation in the ``tracker`` frame, ``R_true = Exp(δθ) R(q)``.

*Why the IMU origin, not the SMR centre.* The SMR centre is ``p + R r`` (``r`` = SMR centre in
``imu_link``, the lever arm). Propagating the SMR point itself needs the angular acceleration
(``α × r``), which the IMU does not measure; differencing the 500 Hz gyro gives
``√2 σ_ω / Δt`` ≈ 4 rad/s² of noise, ≈ 0.23 m/s² on the rig's 60 mm lever arm: 6× the
accelerometer's own sample noise, and correlated from sample to sample. Carrying the IMU origin
makes the strapdown exact and moves the lever arm into the measurement models and the output:
:func:`smr_output` returns the SMR position, velocity (``v + ω × R r``), attitude and angular
rate with their full covariances (first order).

*IMU as process input* (strapdown, not a measurement): with ``a_b = f − b_a``,
``ω_b = ω_m − b_g`` held over a step ``dt``,
``q ← q ⊗ Exp(ω_b dt)``, ``v ← v + R (dt + [ω_b]× dt²/2) a_b + g dt``,
``p ← p + v dt + R (dt²/2 + [ω_b]× dt³/6) a_b + g dt²/2`` (first-order rotation during the step:
at ω = 1 rad/s it changes ``v`` by 5 µm/s per millisecond, which would integrate to mm).
Error dynamics ``δẋ = F δx + w`` with ``δṗ = δv``, ``δv̇ = −[R a_b]× δθ − R δb_a − R n_a``,
``δθ̇ = −R δb_g − R n_g``, biases random walks. ``F`` is nilpotent (``F⁴ = 0``), so
``Φ = I + F dt + F² dt²/2 + F³ dt³/6`` is exact, and ``Qd = ∫₀^dt Φ(s) Qc Φ(s)ᵀ ds`` (a polynomial
of degree 6 in ``s``) is evaluated exactly by 4-point Gauss–Legendre quadrature; the unit
test checks both against Van Loan's matrix exponential. ``u=None`` (no IMU sample yet, or the
held one too old) switches to a constant-velocity model with ``no_imu_accel_noise``.

*Measurements* (both 3-D, through :meth:`ErrorStateEkf.update`):
tracker point ``z = p + R r`` with ``R_z`` from the tracker's range and angle noise
(:func:`~trackerpose_ros.core.spherical.point_covariance` at the measured point) unless
overridden; encoders through the injected nominal forward kinematics
``fk(q) -> (p_smr_tracker (3,), jacobian (3, 6))`` as ``z = fk(q) = p + R r + b_fk`` with
``R_z = J diag(σ_q²) Jᵀ + σ_fk² I``. If ``fk`` also returns the SMR frame's rotation matrix in
``tracker`` (a third value), it is used only to initialise the attitude
(:mod:`~trackerpose_ros.core.fusion_history`); encoders do not update the attitude, because
the nominal kinematics' orientation error (no bias state for it) would bias it.

*Update.* Chi-square gate on the normalised innovation squared with the measurement's
dimension as degrees of freedom (``gate_probability``), Joseph-form covariance, error
injection into the nominal state (quaternion renormalised). The covariance reset Jacobian
``I + [δθ/2]×`` is omitted: injected attitude errors are µrad, the term is ~1e-6 relative.
NEES: :func:`nees`; NIS: ``ErrorStateEkf.nis`` after each update.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincinv

from trackerpose_ros.core.distance_modes import DISTANCE_MODES
from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.quaternion import (
    SMALL_ANGLE_RAD,
    cross,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    skew,
)
from trackerpose_ros.core.spherical import cartesian_to_spherical, point_covariance

STANDARD_GRAVITY_MPS2 = 9.80665  # CGPM 1901; CONTRACT.md: gravity (0, 0, -9.80665) in tracker
ARCSEC_RAD = math.pi / (180.0 * 3600.0)
DEG_RAD = math.pi / 180.0
# 20-bit joint encoder (DESIGN.md: 17–23 bit per revolution); uniform quantisation σ = step/√12.
ENCODER_QUANTUM_RAD = 2.0 * math.pi / 2 ** 20

DIM_X = 19
DIM_DX = 18
# Error-state blocks.
EP, EV, ETH, EBA, EBG, EBF = (slice(3 * i, 3 * i + 3) for i in range(6))
# Nominal-state slices.
XP, XV, XQ, XBA, XBG, XBF = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), \
    slice(13, 16), slice(16, 19)

# 4-point Gauss–Legendre rule on [0, 1]: exact for polynomials of degree ≤ 7.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_GL_NODES = 0.5 * (_GL_X + 1.0)
_GL_WEIGHTS = 0.5 * _GL_W
_I3 = np.eye(3)
_I18 = np.eye(DIM_DX)
_OUTPUT_JACOBIAN = np.zeros((12, DIM_DX))
_OUTPUT_JACOBIAN[0:3, EP] = _OUTPUT_JACOBIAN[3:6, ETH] = _OUTPUT_JACOBIAN[6:9, EV] = _I3
# Distinct step lengths whose quadrature constants are kept (the rig repeats a few).
_RULE_CACHE_SIZE = 64

ForwardKinematics = Callable[[np.ndarray], tuple]


@dataclass(frozen=True)
class EkfParams:
    """Noise densities, measurement noise, gating, history and timing of the fusion filter."""

    # Bosch BMI088 data sheet: accelerometer noise density 175 µg/√Hz.
    accel_noise_density_mps2_per_sqrt_hz: float = param(
        175e-6 * STANDARD_GRAVITY_MPS2, 'accelerometer white-noise density', 'm/s^2/sqrt(Hz)',
        low=1e-9, high=10.0)
    # Bosch BMI088 data sheet: gyroscope noise density 0.014 °/s/√Hz.
    gyro_noise_density_radps_per_sqrt_hz: float = param(
        0.014 * DEG_RAD, 'gyroscope white-noise density', 'rad/s/sqrt(Hz)', low=1e-12, high=1.0)
    # The BMI088 data sheet gives no random walk; Allan-plot values of a Bosch MEMS IMU of the
    # same class (OpenVINS rs_d455/kalibr_imu_chain.yaml), as in core/imu.py's ImuParams.
    accel_bias_random_walk_mps3_per_sqrt_hz: float = param(
        4.1e-5, 'accelerometer bias random-walk density', 'm/s^3/sqrt(Hz)', low=0.0, high=1.0)
    gyro_bias_random_walk_radps2_per_sqrt_hz: float = param(
        1.1e-6, 'gyroscope bias random-walk density', 'rad/s^2/sqrt(Hz)', low=0.0, high=1.0)
    # Uncalibrated absolute accuracy of an industrial robot 0.5–2 mm (ISO 9283 studies, DESIGN.md)
    # varying smoothly over a ~1 m workspace; at SMR speeds of ~0.1–0.3 m/s this is a change of
    # ≈0.3 mm in the first second of motion.
    fk_bias_random_walk_m_per_sqrt_s: float = param(
        3e-4, 'forward-kinematics bias random-walk density', 'm/sqrt(s)', low=0.0, high=1.0)
    # Robot accelerations of a few m/s² (assumed) when no IMU sample is available.
    no_imu_accel_noise_mps2_per_sqrt_hz: float = param(
        2.0, 'white-acceleration density of the constant-velocity model used without IMU',
        'm/s^2/sqrt(Hz)', low=1e-6, high=1e3)
    # Hughes et al. 2011 (API T3): σ_range 1.2 µm, σ_az 0.49″, σ_el 0.69″ (DESIGN.md table).
    tracker_sigma_range_m: float = param(1.2e-6, 'tracker range noise', 'm', low=0.0, high=1e-2)
    tracker_sigma_azimuth_rad: float = param(0.49 * ARCSEC_RAD, 'tracker azimuth noise', 'rad',
                                             low=0.0, high=1e-2)
    tracker_sigma_elevation_rad: float = param(0.69 * ARCSEC_RAD, 'tracker elevation noise',
                                               'rad', low=0.0, high=1e-2)
    # The zero of the tracker's distance (core.point_uncertainty.DistanceZero): how its IFM is
    # set after a beam break, and the ADM's accuracy (Leica AT500 manual / ISO 10360-10:
    # ±(10 µm + 0.3 µm/m) MPE, σ half of it), as the emulated tracker's DistanceModeParams.
    tracker_distance_mode: str = param('ifm_set_by_adm', "the tracker's distance mode (its "
                                       'zero after a beam break)', choices=DISTANCE_MODES)
    tracker_adm_accuracy_constant_m: float = param(10e-6, 'ADM accuracy (MPE), constant part a',
                                                   'm', low=0.0, high=1e-2)
    tracker_adm_accuracy_per_m: float = param(0.3e-6, 'ADM accuracy (MPE), part b proportional '
                                              'to the distance', 'm/m', low=0.0, high=1e-3)
    tracker_sigma_override_m: float = param(
        0.0, 'isotropic tracker point noise replacing the range/angle model (0: use the model)',
        'm', low=0.0, high=1.0)
    encoder_sigma_rad: float = param(ENCODER_QUANTUM_RAD / math.sqrt(12.0),
                                     'joint angle noise (20-bit quantisation)', 'rad',
                                     low=0.0, high=1e-1)
    # Unmodelled white part of the kinematic error (joint flexibility, backlash; assumed).
    fk_white_sigma_m: float = param(1e-6, 'white noise of the forward-kinematics point', 'm',
                                    low=0.0, high=1e-2)
    gate_probability: float = param(0.9999, 'chi-square gate: probability of accepting a '
                                    'consistent measurement', '', low=0.5, high=1.0 - 1e-12)
    # A run of rejections means the filter drifted (long occlusion), not that the sensor lies.
    gate_recovery_count: int = param(5, 'consecutive gate rejections of one sensor after which '
                                     'its next measurement is fused ungated', low=1, high=10000)
    gravity_mps2: tuple[float, ...] = param((0.0, 0.0, -STANDARD_GRAVITY_MPS2),
                                            'gravity in tracker', 'm/s^2', length=3)
    # The rig's mounting (core/kinematics.py RobotParams): SMR centre (0, 0, 0.06) m in tool0,
    # imu_link at (0.035, -0.02, 0.015) m turned +90° about the flange axis; smr ∥ tool0.
    lever_arm_m: tuple[float, ...] = param((0.02, 0.035, 0.045), 'SMR centre in imu_link', 'm',
                                           length=3, low=-2.0, high=2.0)
    imu_to_smr_xyzw: tuple[float, ...] = param(
        (0.0, 0.0, -math.sqrt(0.5), math.sqrt(0.5)),
        'orientation of the smr frame in imu_link [x, y, z, w]', length=4, low=-1.0, high=1.0)
    initial_attitude_xyzw: tuple[float, ...] = param(
        (0.0, 0.0, 0.0, 1.0), 'initial orientation of smr in tracker when the kinematics gives '
        'none [x, y, z, w]', length=4, low=-1.0, high=1.0)
    initial_velocity_sigma_mps: float = param(0.5, 'initial SMR velocity uncertainty', 'm/s',
                                              low=1e-9, high=100.0)
    # Orientation error of the nominal kinematics of an uncalibrated robot: its 0.5–2 mm position
    # error at ~1 m reach (DESIGN.md) is ~0.5–2 mrad. Monte-Carlo NEES: consistent at 2 mrad;
    # from 10 mrad the linearised lever arm leaves the filter overconfident in attitude.
    initial_attitude_sigma_rad: float = param(2e-3, 'initial attitude uncertainty', 'rad',
                                              low=1e-9, high=1.0)
    # BMI088 data sheet: zero-g offset ±20 mg. Zero-rate offset: ±1 °/s in the data sheet, turn-on
    # biases of 0.1–0.2 °/s in core/imu.py. Monte-Carlo NEES: consistent at 0.25 °/s; at 1 °/s
    # some runs leave yaw and gyro bias (weakly observable) overconfident.
    initial_accel_bias_sigma_mps2: float = param(0.2, 'initial accelerometer bias uncertainty',
                                                 'm/s^2', low=1e-9, high=10.0)
    initial_gyro_bias_sigma_radps: float = param(0.25 * DEG_RAD, 'initial gyro bias uncertainty',
                                                 'rad/s', low=1e-12, high=1.0)
    initial_fk_bias_sigma_m: float = param(1e-3, 'initial forward-kinematics bias uncertainty',
                                           'm', low=1e-9, high=1.0)
    history_s: float = param(0.2, 'rewind/replay history length', 's', low=0.0, high=10.0)
    sync_mode: str = param('stamp', 'fuse in stamp order (stamp) or arrival order with the '
                           'arrival time as the stamp (arrival)', choices=('stamp', 'arrival'))
    # CONTRACT.md: tracker 1000 Hz, /imu/data 500 Hz, /joint_states 250 Hz.
    output_rate_hz: float = param(1000.0, 'rate of the estimate grid (tracker trigger instants)',
                                  'Hz', low=1.0, high=20000.0)
    tracker_rate_hz: float = param(1000.0, 'nominal tracker point rate', 'Hz', low=1.0,
                                   high=20000.0)
    imu_rate_hz: float = param(500.0, 'nominal IMU rate', 'Hz', low=1.0, high=20000.0)
    encoder_rate_hz: float = param(250.0, 'nominal joint encoder rate', 'Hz', low=1.0,
                                   high=20000.0)
    tracker_timeout_s: float = param(0.01, 'tracker silent this long: fusion stops waiting for it',
                                     's', low=1e-4, high=10.0)
    imu_timeout_s: float = param(0.02, 'IMU silent this long: stop waiting; an IMU sample older '
                                 'than this is not used as input', 's', low=1e-4, high=10.0)
    encoder_timeout_s: float = param(0.04, 'encoders silent this long: fusion stops waiting',
                                     's', low=1e-4, high=10.0)

    def __post_init__(self) -> None:
        validate(self)
        for name in ('imu_to_smr_xyzw', 'initial_attitude_xyzw'):
            norm = math.sqrt(sum(c * c for c in getattr(self, name)))
            if abs(norm - 1.0) > 1e-6:
                raise ValueError(f'{name} must be a unit quaternion, got norm {norm:.9g}')


# Each fused sensor (core.fusion_history.SENSORS): its timeout and nominal-rate fields of EkfParams.
SENSOR_FIELDS = {'tracker': ('tracker_timeout_s', 'tracker_rate_hz'),
                 'imu': ('imu_timeout_s', 'imu_rate_hz'),
                 'encoders': ('encoder_timeout_s', 'encoder_rate_hz')}


def sensor_timeout_s(params: EkfParams, sensor: str) -> float:
    """How long ``sensor`` may be silent before fusion stops waiting for it [s]."""
    return getattr(params, SENSOR_FIELDS[sensor][0])


def sensor_rate_hz(params: EkfParams, sensor: str) -> float:
    """The nominal rate of ``sensor`` [Hz]."""
    return getattr(params, SENSOR_FIELDS[sensor][1])


@dataclass(frozen=True)
class SmrEstimate:
    """The SMR centre's state at one instant, ready for ``nav_msgs/Odometry`` (all ``tracker``).

    ``pose_covariance`` is over ``(x, y, z, rotation about x, y, z)`` (rotation errors in the
    ``tracker`` frame), ``twist_covariance`` over ``(v_x, v_y, v_z, ω_x, ω_y, ω_z)``, as in the
    ``Odometry`` message (the node decides the twist's frame convention).
    """

    stamp_ns: int
    position_m: np.ndarray
    velocity_mps: np.ndarray
    orientation_xyzw: np.ndarray
    angular_velocity_radps: np.ndarray
    pose_covariance: np.ndarray
    twist_covariance: np.ndarray
    # Not the filter's estimate: an instant answered before the filter could (the latest input
    # held, zero velocity; fusion_stage's placeholders). The message is the same either way.
    placeholder: bool = False


def strapdown(x: np.ndarray, u: np.ndarray | None, dt_s: float,
              gravity_mps2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One strapdown step of the nominal state, and the error dynamics ``F`` at its start.

    With the IMU sample ``u = [f (3), ω (3)]`` held (``a_b = f − b_a``, ``ω_b = ω − b_g``):
    ``q ⊗ Exp(ω_b dt)``, ``v + R (a_b dt + ω_b × a_b dt²/2) + g dt``,
    ``p + v dt + R (a_b dt²/2 + ω_b × a_b dt³/6) + g dt²/2``. ``u=None`` is the
    constant-velocity model (no IMU): only ``p`` moves. ``F`` is the continuous 18×18 error
    matrix. Scalar arithmetic on Python floats: ~5× faster than numpy on 3-vectors.

    Returns
    -------
    x_next : ndarray (19,)
    F : ndarray (18, 18)
    """
    F = np.zeros((DIM_DX, DIM_DX))
    F[EP, EV] = _I3
    if u is None:
        out = x.copy()
        out[XP] += x[XV] * dt_s
        return out, F
    px, py, pz, vx, vy, vz, qx, qy, qz, qw, bax, bay, baz, bgx, bgy, bgz = x[:16].tolist()
    fx, fy, fz, wx, wy, wz = u.tolist()
    gx, gy, gz = gravity_mps2.tolist()
    ax, ay, az = fx - bax, fy - bay, fz - baz
    wx, wy, wz = wx - bgx, wy - bgy, wz - bgz
    r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qz * qw), \
        2.0 * (qx * qz + qy * qw)
    r10, r11, r12 = 2.0 * (qx * qy + qz * qw), 1.0 - 2.0 * (qx * qx + qz * qz), \
        2.0 * (qy * qz - qx * qw)
    r20, r21, r22 = 2.0 * (qx * qz - qy * qw), 2.0 * (qy * qz + qx * qw), \
        1.0 - 2.0 * (qx * qx + qy * qy)
    tx, ty, tz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax  # ω_b × a_b
    h2 = 0.5 * dt_s * dt_s
    h3 = h2 * dt_s / 3.0
    # Body-frame velocity and position increments, then rotated to tracker.
    dvx, dvy, dvz = ax * dt_s + tx * h2, ay * dt_s + ty * h2, az * dt_s + tz * h2
    dpx, dpy, dpz = ax * h2 + tx * h3, ay * h2 + ty * h3, az * h2 + tz * h3
    # q ⊗ Exp(ω_b dt), renormalised.
    ex, ey, ez = wx * dt_s, wy * dt_s, wz * dt_s
    angle = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 0.5 - angle * angle / 48.0 if angle < SMALL_ANGLE_RAD else math.sin(0.5 * angle) / angle
    ex, ey, ez, ew = k * ex, k * ey, k * ez, math.cos(0.5 * angle)
    nx = qw * ex + qx * ew + qy * ez - qz * ey
    ny = qw * ey - qx * ez + qy * ew + qz * ex
    nz = qw * ez + qx * ey - qy * ex + qz * ew
    nw = qw * ew - qx * ex - qy * ey - qz * ez
    norm = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
    out = np.array([
        px + vx * dt_s + r00 * dpx + r01 * dpy + r02 * dpz + gx * h2,
        py + vy * dt_s + r10 * dpx + r11 * dpy + r12 * dpz + gy * h2,
        pz + vz * dt_s + r20 * dpx + r21 * dpy + r22 * dpz + gz * h2,
        vx + r00 * dvx + r01 * dvy + r02 * dvz + gx * dt_s,
        vy + r10 * dvx + r11 * dvy + r12 * dvz + gy * dt_s,
        vz + r20 * dvx + r21 * dvy + r22 * dvz + gz * dt_s,
        nx / norm, ny / norm, nz / norm, nw / norm,
        bax, bay, baz, bgx, bgy, bgz, *x[XBF].tolist()])
    # δv̇ = −[R a_b]× δθ − R δb_a,  δθ̇ = −R δb_g.
    cx = r00 * ax + r01 * ay + r02 * az
    cy = r10 * ax + r11 * ay + r12 * az
    cz = r20 * ax + r21 * ay + r22 * az
    F[EV, ETH] = ((0.0, cz, -cy), (-cz, 0.0, cx), (cy, -cx, 0.0))
    F[EV, EBA] = F[ETH, EBG] = ((-r00, -r01, -r02), (-r10, -r11, -r12), (-r20, -r21, -r22))
    return out, F


def process_noise_psd(params: EkfParams, imu: bool) -> np.ndarray:
    """Diagonal of the continuous white-noise PSD ``Qc`` on the error state (isotropic blocks).

    The accelerometer and gyro noises enter ``δv`` and ``δθ`` through the rotation ``−R``; their
    PSDs are isotropic, so ``R Qc Rᵀ = Qc`` and the rotation drops out.
    """
    accel = params.accel_noise_density_mps2_per_sqrt_hz if imu \
        else params.no_imu_accel_noise_mps2_per_sqrt_hz
    densities = (0.0, accel, params.gyro_noise_density_radps_per_sqrt_hz,
                 params.accel_bias_random_walk_mps3_per_sqrt_hz,
                 params.gyro_bias_random_walk_radps2_per_sqrt_hz,
                 params.fk_bias_random_walk_m_per_sqrt_s)
    return np.repeat(np.square(densities), 3)


def quadrature_rule(qc_diag: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The dt-dependent constants of :func:`discrete_error_model` (cacheable per ``dt_s``).

    Returns ``coef`` (5×3): the coefficients of ``F, F², F³`` in ``Φ(s)`` at the four
    Gauss–Legendre nodes and at ``dt_s``; ``scale`` (4×1×n): ``sqrt(w_k dt Qc)``.
    """
    s = np.append(_GL_NODES * dt_s, dt_s)
    coef = np.stack((s, 0.5 * s * s, s ** 3 / 6.0), axis=1)
    scale = np.sqrt(_GL_WEIGHTS * dt_s)[:, None, None] * np.sqrt(qc_diag)[None, None, :]
    return coef, scale


def discrete_error_model(F: np.ndarray, qc_diag: np.ndarray, dt_s: float,
                         rule: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``(Φ, Qd)`` of ``δẋ = F δx + w``, ``E[w wᵀ] = diag(qc_diag) δ(t)``, over ``dt_s``.

    Exact (to rounding) for a constant nilpotent ``F`` with ``F⁴ = 0``: ``Φ(s)`` is a cubic in
    ``s``, ``Qd = ∫₀^dt Φ(s) Qc Φ(s)ᵀ ds`` a degree-6 polynomial integral, which 4-point
    Gauss–Legendre quadrature integrates exactly. ``rule`` is
    ``quadrature_rule(qc_diag, dt_s)``, passed in when cached.
    """
    n = F.shape[0]
    coef, scale = quadrature_rule(qc_diag, dt_s) if rule is None else rule
    powers = np.empty((3, n, n))
    powers[0] = F
    np.matmul(F, F, out=powers[1])
    np.matmul(powers[1], F, out=powers[2])
    phis = (coef @ powers.reshape(3, -1))
    phis[:, ::n + 1] += 1.0
    phis = phis.reshape(5, n, n)
    roots = (phis[:4] * scale).transpose(1, 0, 2).reshape(n, 4 * n)
    return phis[4], roots @ roots.T


def all_finite(values: np.ndarray | None) -> bool:
    """``values`` is not ``None`` and has no NaN or infinity."""
    return values is not None and bool(np.isfinite(values).all())


def _inverse_spd(S: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive-definite matrix; 3×3 by cofactors (5× faster)."""
    if S.shape != (3, 3):
        return np.linalg.inv(S)
    a, b, c, _, d, e, _, _, f = S.ravel().tolist()
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]) / det


def chi2_gate(probability: float, dim: int) -> float:
    """NIS threshold accepting a consistent ``dim``-dimensional innovation with ``probability``.

    The χ²(dim) quantile ``2 · P⁻¹(dim/2, probability)`` (``P`` the regularised lower incomplete
    gamma function), as ``scipy.stats.chi2.ppf`` computes it; scipy.stats itself would add
    ~0.25 s to the fusion node's start-up.
    """
    return float(2.0 * gammaincinv(0.5 * dim, probability))


def state_error(x_true: np.ndarray, x_est: np.ndarray) -> np.ndarray:
    """Error state ``δx`` (18) with ``x_true = x_est ⊕ δx`` (attitude error in ``tracker``)."""
    err = np.empty(DIM_DX)
    err[EP] = x_true[XP] - x_est[XP]
    err[EV] = x_true[XV] - x_est[XV]
    err[ETH] = quat_log(quat_multiply(x_true[XQ], quat_conjugate(x_est[XQ])))
    err[9:] = x_true[10:] - x_est[10:]
    return err


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray) -> float:
    """Normalised estimation error squared ``δxᵀ P⁻¹ δx`` (χ² with 18 dof if consistent)."""
    err = state_error(x_true, x_est)
    return float(err @ np.linalg.solve(P, err))


def smr_output(x: np.ndarray, P: np.ndarray, angular_rate_radps: np.ndarray | None,
               stamp_ns: int, lever_arm_m: np.ndarray, imu_to_smr_xyzw: np.ndarray,
               gyro_sample_var: float) -> SmrEstimate:
    """SMR centre position, velocity, attitude and angular rate with covariances at ``x, P``.

    Parameters
    ----------
    angular_rate_radps : ndarray (3,) or None
        The held gyro sample (``imu_link``); ``None`` (no IMU) reports a zero angular rate.
    lever_arm_m : ndarray (3,)
        SMR centre in ``imu_link``.
    imu_to_smr_xyzw : ndarray (4,)
        Orientation of ``smr`` in ``imu_link``.
    gyro_sample_var : float
        Variance of one gyro sample per axis [(rad/s)²] (density² × rate).
    """
    rot = quat_to_matrix(x[XQ])
    lever_t = rot @ lever_arm_m
    if angular_rate_radps is None:
        omega_b = np.zeros(3)
    else:
        omega_b = angular_rate_radps - x[XBG]
        # The sample's noise enters the output exactly as gyro-bias uncertainty does.
        P = P.copy()
        P[EBG, EBG] += gyro_sample_var * _I3
    omega_t = rot @ omega_b
    turn_t = cross(omega_t, lever_t)
    # Rows (p, θ, v, ω) of the SMR output over the error state; constant blocks in the template.
    jac = _OUTPUT_JACOBIAN.copy()
    jac[0:3, ETH] = skew(-lever_t)
    jac[6:9, ETH] = skew(-turn_t)
    jac[6:9, EBG] = rot @ skew(lever_arm_m)
    jac[9:12, ETH] = skew(-omega_t)
    jac[9:12, EBG] = -rot
    cov = jac @ P @ jac.T
    return SmrEstimate(stamp_ns=stamp_ns, position_m=x[XP] + lever_t,
                       velocity_mps=x[XV] + turn_t,
                       orientation_xyzw=quat_multiply(x[XQ], imu_to_smr_xyzw),
                       angular_velocity_radps=omega_t, pose_covariance=cov[:6, :6],
                       twist_covariance=cov[6:, 6:])


class ErrorStateEkf:
    """Error-state EKF of the flange (see the module docstring for the state).

    Parameters
    ----------
    params : EkfParams
        Noise densities, measurement noise, gate, mounting.
    fk : callable
        Nominal forward kinematics ``fk(joint_angles_rad (6,)) -> (p_smr_tracker_m (3,),
        jacobian (3, 6)[, rotation_tracker_smr (3, 3)])``.
    """

    def __init__(self, params: EkfParams, fk: ForwardKinematics) -> None:
        self.params = params
        self.fk = fk
        self.x = np.zeros(DIM_X)
        self.x[9] = 1.0
        self.P = np.eye(DIM_DX)
        self.F = np.eye(DIM_DX)
        self.Q = np.zeros((DIM_DX, DIM_DX))
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self.z: np.ndarray | None = None
        self.R: np.ndarray | None = None
        self.y = np.zeros(3)
        self.S = np.eye(3)
        self.SI = np.eye(3)
        self.K = np.zeros((DIM_DX, 3))
        self.nis = 0.0
        self.accepted = True
        self._gravity = np.asarray(params.gravity_mps2, dtype=float)
        self._lever = np.asarray(params.lever_arm_m, dtype=float)
        self._q_imu_smr = np.asarray(params.imu_to_smr_xyzw, dtype=float)
        self._gyro_sample_var = params.gyro_noise_density_radps_per_sqrt_hz ** 2 \
            * params.imu_rate_hz
        self._qc = {imu: process_noise_psd(params, imu) for imu in (True, False)}
        self._rules: dict[tuple[bool, float], tuple[np.ndarray, np.ndarray]] = {}
        self._h_point = np.zeros((3, DIM_DX))
        self._h_point[:, EP] = _I3
        self._h_fk = self._h_point.copy()
        self._h_fk[:, EBF] = _I3
        self._gates: dict[int, float] = {}
        self._joint_var = params.encoder_sigma_rad ** 2
        self._fk_var = params.fk_white_sigma_m ** 2

    # -- state ------------------------------------------------------------------------------
    def initialize(self, p_smr_m: np.ndarray, q_tracker_smr_xyzw: np.ndarray,
                   position_cov_m2: np.ndarray,
                   v_smr_mps: np.ndarray = (0.0, 0.0, 0.0)) -> None:
        """Set the state from an SMR position and attitude; biases zero, ``P`` from params.

        The SMR-frame uncertainties (position ``position_cov_m2``, velocity and attitude from
        ``params``) are mapped to the IMU origin through the lever arm.
        """
        p_smr = check_shape('p_smr_m', p_smr_m, (3,))
        cov = check_shape('position_cov_m2', position_cov_m2, (3, 3))
        q_imu = quat_normalize(quat_multiply(check_shape('q_tracker_smr_xyzw',
                                                         q_tracker_smr_xyzw, (4,)),
                                             quat_conjugate(self._q_imu_smr)))
        lever_t = quat_to_matrix(q_imu) @ self._lever
        self.x = np.concatenate((p_smr - lever_t, check_shape('v_smr_mps', v_smr_mps, (3,)),
                                 q_imu, np.zeros(9)))
        p = self.params
        sigmas = np.repeat([0.0, p.initial_velocity_sigma_mps, p.initial_attitude_sigma_rad,
                            p.initial_accel_bias_sigma_mps2, p.initial_gyro_bias_sigma_radps,
                            p.initial_fk_bias_sigma_m], 3)
        p_smr_frame = np.diag(sigmas ** 2)
        p_smr_frame[EP, EP] = cov
        to_imu = np.eye(DIM_DX)
        to_imu[EP, ETH] = skew(lever_t)  # δp_imu = δp_smr + [R r]× δθ
        self.P = to_imu @ p_smr_frame @ to_imu.T
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()

    def smr_estimate(self, stamp_ns: int,
                     angular_rate_radps: np.ndarray | None = None) -> SmrEstimate:
        """The SMR's state now (:func:`smr_output`) with the held gyro sample, if any."""
        return smr_output(self.x, self.P, angular_rate_radps, stamp_ns, self._lever,
                          self._q_imu_smr, self._gyro_sample_var)

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of ``(x, P)``."""
        return self.x.copy(), self.P.copy()

    def set_state(self, x: np.ndarray, P: np.ndarray) -> None:
        """Restore ``(x, P)`` (copies are taken)."""
        self.x = check_shape('x', x, (DIM_X,)).copy()
        self.P = check_shape('P', P, (DIM_DX, DIM_DX)).copy()

    # -- predict ----------------------------------------------------------------------------
    def predict(self, dt_s: float, u: np.ndarray | None = None) -> None:
        """Propagate by ``dt_s`` with the IMU sample ``u = [f [m/s²] (3), ω [rad/s] (3)]``
        (``imu_link``) held; ``u=None`` uses the constant-velocity model."""
        if u is not None:
            u = np.asarray(u, dtype=float)
        imu = u is not None
        rule = self._rules.get((imu, dt_s))
        if rule is None:
            if len(self._rules) >= _RULE_CACHE_SIZE:
                self._rules.clear()
            rule = self._rules[imu, dt_s] = quadrature_rule(self._qc[imu], dt_s)
        self.x, F = strapdown(self.x, u, dt_s, self._gravity)
        self.F, self.Q = discrete_error_model(F, self._qc[imu], dt_s, rule)
        self.P = self.F @ self.P @ self.F.T + self.Q
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    # -- update -----------------------------------------------------------------------------
    def update(self, z: np.ndarray | None, HJacobian: Callable, Hx: Callable,
               R: np.ndarray, args: tuple = (), hx_args: tuple = (), gated: bool = True) -> bool:
        """filterpy-shaped update: ``H = HJacobian(x, *args)`` (rows over the 18-D error
        state), predicted measurement ``Hx(x, *hx_args)``. Returns whether it was fused.

        ``z=None`` is a dropout: the posterior is the prior. ``gated=False`` skips the
        chi-square gate (``nis`` is still computed).
        """
        if z is None:
            return self._skip()
        return self._fuse(np.asarray(z, dtype=float), HJacobian(self.x, *args),
                          Hx(self.x, *hx_args), np.asarray(R, dtype=float), gated)

    def update_tracker(self, point_m: np.ndarray | None, R: np.ndarray | None = None,
                       gated: bool = True) -> bool:
        """Fuse a tracker point (SMR centre in ``tracker``); ``None`` or NaN is a dropout.

        ``R`` defaults to the range/angle model at the measured point (or the override).
        """
        if not all_finite(point_m):
            return self._skip()
        z = np.asarray(point_m, dtype=float)
        if R is None:
            R = self.tracker_covariance(z)
        H, lever_t = self._point_jacobian(fk_bias=False)
        return self._fuse(z, H, self.x[XP] + lever_t, R, gated)

    def update_encoders(self, joint_angles_rad: np.ndarray | None,
                        R: np.ndarray | None = None, gated: bool = True) -> bool:
        """Fuse joint angles through the nominal kinematics; ``None`` or NaN is a dropout.

        ``R`` (3×3, on the FK point) defaults to ``J diag(σ_q²) Jᵀ + σ_fk² I``.
        """
        if not all_finite(joint_angles_rad):
            return self._skip()
        result = self.fk(np.asarray(joint_angles_rad, dtype=float))
        z, jac = np.asarray(result[0], dtype=float), np.asarray(result[1], dtype=float)
        if R is None:
            R = self._joint_var * (jac @ jac.T) + self._fk_var * np.eye(3)
        H, lever_t = self._point_jacobian(fk_bias=True)
        return self._fuse(z, H, self.x[XP] + lever_t + self.x[XBF], R, gated)

    def tracker_covariance(self, point_m: np.ndarray) -> np.ndarray:
        """Measurement covariance [m²] of a tracker point (range/angle model or override)."""
        p = self.params
        if p.tracker_sigma_override_m > 0.0:
            return p.tracker_sigma_override_m ** 2 * np.eye(3)
        distance, az, el = cartesian_to_spherical(point_m)
        return point_covariance(distance, az, el, p.tracker_sigma_range_m,
                                p.tracker_sigma_azimuth_rad, p.tracker_sigma_elevation_rad)

    @property
    def log_likelihood(self) -> float:
        """Log-likelihood of the last innovation, ``log N(y; 0, S)``."""
        dim = self.y.shape[0]
        _, logdet = np.linalg.slogdet(self.S)
        return -0.5 * (self.nis + logdet + dim * math.log(2.0 * math.pi))

    @property
    def likelihood(self) -> float:
        return math.exp(self.log_likelihood)

    @property
    def mahalanobis(self) -> float:
        return math.sqrt(self.nis)

    def _point_jacobian(self, fk_bias: bool) -> tuple[np.ndarray, np.ndarray]:
        """``H`` of a measured SMR point (plus the FK bias), and the lever arm in tracker."""
        lever_t = quat_to_matrix(self.x[XQ]) @ self._lever
        H = self._h_fk if fk_bias else self._h_point
        H[:, ETH] = skew(-lever_t)
        return H, lever_t

    def _skip(self) -> bool:
        self.z = None
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        return False

    def _fuse(self, z: np.ndarray, H: np.ndarray, hx: np.ndarray, R: np.ndarray,
              gated: bool) -> bool:
        dim = z.shape[0]
        gate = self._gates.get(dim)
        if gate is None:
            gate = self._gates[dim] = chi2_gate(self.params.gate_probability, dim)
        self.z, self.R = z, R
        PHt = self.P @ H.T
        self.S = H @ PHt + R
        self.SI = _inverse_spd(self.S)
        self.y = z - hx
        self.nis = float(self.y @ self.SI @ self.y)
        self.accepted = self.nis <= gate or not gated
        if not self.accepted:
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            return False
        self.K = PHt @ self.SI
        self._inject(self.K @ self.y)
        I_KH = _I18 - self.K @ H
        P = I_KH @ self.P @ I_KH.T + self.K @ R @ self.K.T
        self.P = 0.5 * (P + P.T)
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        return True

    def _inject(self, dx: np.ndarray) -> None:
        x = self.x
        x[XP] += dx[EP]
        x[XV] += dx[EV]
        x[XQ] = quat_normalize(quat_multiply(quat_exp(dx[ETH]), x[XQ]))
        x[10:] += dx[9:]
