"""Kinematics of the 6-joint robot carrying the SMR and the IMU (standard Denavit–Hartenberg).

The robot is a Universal Robots UR10. Its nominal standard-DH table is the one the manufacturer
publishes ("DH parameters for calculations of kinematics and dynamics", universal-robots.com
support article): ``a = (0, -0.612, -0.5723, 0, 0, 0) m``, ``d = (0.1273, 0, 0, 0.163941, 0.1157,
0.0922) m``, ``alpha = (π/2, 0, 0, π/2, -π/2, 0)``, zero joint offsets. Link ``i`` goes from frame
``i-1`` to frame ``i`` by ``Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)`` with ``θ_i = q_i + offset_i``; frame 6
is the flange (``tool0``).

The *true* robot is the nominal table plus injected calibration errors (``error_*``); the rig's
truth uses it, estimators and calibration use the nominal table. Joints 2, 3 and 4 have parallel
axes: the ``d`` offsets along them act only through their sum, and a tilt of one of them within
the plane of the arm is not a small change of the DH table, so a calibration of those links needs
a parallel-axis parametrisation (Hayati's ``β``).

Frames (CONTRACT.md): ``robot_base`` is placed in ``tracker`` by ``base_position_m`` and
``base_rpy_rad`` (URDF roll–pitch–yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``); ``smr`` and ``imu_link``
are rigid on ``tool0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import ArrayLike

from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.quaternion import matrix_from_rpy

_HALF_PI = math.pi / 2.0
_TWO_PI = 2.0 * math.pi
_CROSS_I = np.array([1, 2, 0])
_CROSS_J = np.array([2, 0, 1])
_IDENTITY = np.eye(4)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class RobotParams:
    """The robot and where it stands (YAML section ``robot``)."""

    # UR10 standard-DH table (Universal Robots support article "DH parameters for calculations of
    # kinematics and dynamics").
    dh_a_m: tuple[float, ...] = param(
        (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0), 'nominal DH link lengths a_i', 'm',
        low=-3.0, high=3.0, length=6)
    dh_d_m: tuple[float, ...] = param(
        (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922), 'nominal DH link offsets d_i', 'm',
        low=-3.0, high=3.0, length=6)
    dh_alpha_rad: tuple[float, ...] = param(
        (_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0), 'nominal DH link twists alpha_i', 'rad',
        low=-math.pi, high=math.pi, length=6)
    dh_theta_offset_rad: tuple[float, ...] = param(
        (0.0,) * 6, 'nominal DH joint offsets theta_i - q_i', 'rad',
        low=-math.pi, high=math.pi, length=6)
    # Injected calibration errors (true = nominal + error), of the order identified on UR-class
    # arms (0.1-0.2 mm, 0.1-0.2 mrad per link). Over the default trajectory they move the SMR by
    # 0.27-0.35 mm: inside the 0.5-2 mm uncalibrated absolute accuracy of ISO 9283 studies
    # (DESIGN.md §2), on the good side, as for a factory-calibrated arm.
    error_a_m: tuple[float, ...] = param(
        (0.0, 2.0e-4, -1.5e-4, 0.0, 0.0, 0.0), 'DH a_i error (true - nominal)', 'm',
        low=-0.01, high=0.01, length=6)
    error_d_m: tuple[float, ...] = param(
        (1.0e-4, 0.0, 0.0, -1.2e-4, 1.5e-4, -8.0e-5), 'DH d_i error (true - nominal)', 'm',
        low=-0.01, high=0.01, length=6)
    error_alpha_rad: tuple[float, ...] = param(
        (1.5e-4, -1.0e-4, 1.2e-4, -1.5e-4, 1.0e-4, 0.0), 'DH alpha_i error (true - nominal)',
        'rad', low=-0.01, high=0.01, length=6)
    error_theta_rad: tuple[float, ...] = param(
        (1.0e-4, -1.5e-4, 1.2e-4, 2.0e-4, -1.5e-4, 1.0e-4),
        'joint zero-offset error (true - nominal)', 'rad', low=-0.01, high=0.01, length=6)
    # The tracker head stands on a tripod 1.5 m above the floor; the robot base is on the floor
    # 4.6 m away along +x. At q = 0 the UR10 arm points along -x of its base, i.e. towards the
    # tracker.
    base_position_m: tuple[float, ...] = param(
        (4.6, 0.4, -1.5), 'robot_base origin in tracker', 'm', low=-100.0, high=100.0, length=3)
    base_rpy_rad: tuple[float, ...] = param(
        (0.0, 0.0, 0.0), 'robot_base roll, pitch, yaw in tracker', 'rad',
        low=-math.pi, high=math.pi, length=3)
    # A 1.5-inch SMR in a nest on a short bracket: its centre 60 mm out along the flange axis.
    flange_to_smr_m: tuple[float, ...] = param(
        (0.0, 0.0, 0.06), 'SMR centre in tool0', 'm', low=-1.0, high=1.0, length=3)
    # The IMU board beside the nest, turned 90° about the flange axis.
    flange_to_imu_m: tuple[float, ...] = param(
        (0.035, -0.02, 0.015), 'imu_link origin in tool0', 'm', low=-1.0, high=1.0, length=3)
    flange_to_imu_rpy_rad: tuple[float, ...] = param(
        (0.0, 0.0, _HALF_PI), 'imu_link roll, pitch, yaw in tool0', 'rad',
        low=-math.pi, high=math.pi, length=3)
    # UR10 data sheet: working range ±360° on every joint.
    joint_lower_rad: tuple[float, ...] = param(
        (-_TWO_PI,) * 6, 'joint lower limits', 'rad', low=-_TWO_PI, high=_TWO_PI, length=6)
    joint_upper_rad: tuple[float, ...] = param(
        (_TWO_PI,) * 6, 'joint upper limits', 'rad', low=-_TWO_PI, high=_TWO_PI, length=6)

    def __post_init__(self) -> None:
        validate(self)
        for i, (low, high) in enumerate(zip(self.joint_lower_rad, self.joint_upper_rad,
                                            strict=True)):
            if low >= high:
                raise ValueError(f'joint_lower_rad[{i}] [rad] = {low!r} must be below '
                                 f'joint_upper_rad[{i}] = {high!r}')


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True, eq=False)
class DhTable:
    """A standard-DH table of six revolute joints (arrays of shape ``(6,)``, read-only).

    The link transform is affine in ``(cos θ, sin θ)``: ``T_i = C_i + cos θ_i P_i + sin θ_i Q_i``;
    the constant parts ``C``, ``P``, ``Q`` (each ``(6, 4, 4)``) are built once here.
    """

    a_m: np.ndarray
    d_m: np.ndarray
    alpha_rad: np.ndarray
    theta_offset_rad: np.ndarray
    constant_part: np.ndarray = field(init=False, repr=False)
    cos_part: np.ndarray = field(init=False, repr=False)
    sin_part: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ('a_m', 'd_m', 'alpha_rad', 'theta_offset_rad'):
            object.__setattr__(self, name, _frozen(check_shape(name, getattr(self, name), (6,))))
        ca, sa = np.cos(self.alpha_rad), np.sin(self.alpha_rad)
        constant, cos_part, sin_part = np.zeros((3, 6, 4, 4))
        constant[:, 2, 1], constant[:, 2, 2], constant[:, 2, 3] = sa, ca, self.d_m
        constant[:, 3, 3] = 1.0
        cos_part[:, 0, 0], cos_part[:, 0, 3] = 1.0, self.a_m
        cos_part[:, 1, 1], cos_part[:, 1, 2] = ca, -sa
        sin_part[:, 0, 1], sin_part[:, 0, 2] = -ca, sa
        sin_part[:, 1, 0], sin_part[:, 1, 3] = 1.0, self.a_m
        object.__setattr__(self, 'constant_part', _frozen(constant))
        object.__setattr__(self, 'cos_part', _frozen(cos_part))
        object.__setattr__(self, 'sin_part', _frozen(sin_part))


class KinematicModel(NamedTuple):
    """Everything needed to place the SMR and the IMU in ``tracker`` for one DH table."""

    dh: DhTable
    tracker_base: np.ndarray
    """Pose of ``robot_base`` in ``tracker`` (4×4)."""
    smr_in_flange_h: np.ndarray
    """SMR centre in ``tool0``, homogeneous ``(x, y, z, 1)`` [m]."""
    flange_imu: np.ndarray
    """Pose of ``imu_link`` in ``tool0`` (4×4)."""


def _frozen(array: ArrayLike) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def pose_from_xyz_rpy(xyz_m: ArrayLike, rpy_rad: ArrayLike) -> np.ndarray:
    """Homogeneous 4×4 transform from a translation and URDF roll–pitch–yaw angles."""
    pose = np.eye(4)
    pose[:3, :3] = matrix_from_rpy(check_shape('rpy_rad', rpy_rad, (3,)))
    pose[:3, 3] = check_shape('xyz_m', xyz_m, (3,))
    return pose


def dh_transform(a_m: float, alpha_rad: float, d_m: float, theta_rad: float) -> np.ndarray:
    """Standard-DH link transform ``Rz(θ) Tz(d) Tx(a) Rx(α)`` (4×4)."""
    ct, st = math.cos(theta_rad), math.sin(theta_rad)
    ca, sa = math.cos(alpha_rad), math.sin(alpha_rad)
    return np.array([[ct, -st * ca, st * sa, a_m * ct],
                     [st, ct * ca, -ct * sa, a_m * st],
                     [0.0, sa, ca, d_m],
                     [0.0, 0.0, 0.0, 1.0]])


def link_transforms(q_rad: np.ndarray, dh: DhTable) -> np.ndarray:
    """The six link transforms ``T_{i-1,i}`` at joint angles ``q_rad``, shape ``(6, 4, 4)``
    (``(n, 6, 4, 4)`` for joint angles of shape ``(n, 6)``)."""
    theta = np.asarray(q_rad, dtype=float) + dh.theta_offset_rad
    links = np.cos(theta)[..., None, None] * dh.cos_part
    links += dh.constant_part
    links += np.sin(theta)[..., None, None] * dh.sin_part
    return links


def forward_kinematics(q_rad: np.ndarray, dh: DhTable) -> np.ndarray:
    """Pose of the flange (``tool0``) in ``robot_base`` at joint angles ``q_rad`` (4×4)."""
    t0, t1, t2, t3, t4, t5 = link_transforms(q_rad, dh)
    return t0 @ t1 @ t2 @ t3 @ t4 @ t5


def joint_frames(q_rad: np.ndarray, dh: DhTable) -> np.ndarray:
    """Poses of DH frames 0…6 in ``robot_base``, shape ``(7, 4, 4)`` (frame 0 is the base);
    ``(n, 7, 4, 4)`` for joint angles of shape ``(n, 6)``.

    Joint ``i`` (1…6) turns about the z axis of frame ``i-1``, through its origin.
    """
    links = link_transforms(q_rad, dh)
    if links.ndim == 3:
        t0, t1, t2, t3, t4, t5 = links
        f2 = t0 @ t1
        f3 = f2 @ t2
        f4 = f3 @ t3
        f5 = f4 @ t4
        return np.array((_IDENTITY, t0, f2, f3, f4, f5, f5 @ t5))
    frames = np.empty(links.shape[:-3] + (7, 4, 4))
    frames[..., 0, :, :] = _IDENTITY
    frames[..., 1, :, :] = links[..., 0, :, :]
    for i in range(1, 6):
        frames[..., i + 1, :, :] = frames[..., i, :, :] @ links[..., i, :, :]
    return frames


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product along the last axis of ``(..., 3)`` arrays (faster than ``np.cross`` for
    small arrays)."""
    return (u.take(_CROSS_I, -1) * v.take(_CROSS_J, -1)
            - u.take(_CROSS_J, -1) * v.take(_CROSS_I, -1))


class FlangeMotion(NamedTuple):
    """Pose, velocity and acceleration of the flange in ``robot_base``."""

    pose: np.ndarray
    """Pose of ``tool0`` in ``robot_base`` (4×4)."""
    omega_radps: np.ndarray
    """Angular velocity of the flange (3,)."""
    alpha_radps2: np.ndarray
    """Angular acceleration of the flange (3,)."""
    velocity_mps: np.ndarray
    """Velocity of the flange origin (3,)."""
    acceleration_mps2: np.ndarray
    """Acceleration of the flange origin (3,)."""


def flange_motion(q_rad: np.ndarray, qd_radps: np.ndarray, qdd_radps2: np.ndarray,
                  dh: DhTable) -> FlangeMotion:
    """Flange pose, twist and acceleration from joint positions, rates and accelerations.

    Outward recursion in the base frame (the base is fixed): with ``z_i``, ``o_i`` the axis and
    origin of frame ``i``, link ``i`` turns at ``ω_i = ω_{i-1} + z_{i-1} q̇_i`` with
    ``ω̇_i = ω̇_{i-1} + z_{i-1} q̈_i + ω_{i-1} × z_{i-1} q̇_i``, and the origins move as
    ``v_i = v_{i-1} + ω_i × r_i``, ``a_i = a_{i-1} + ω̇_i × r_i + ω_i × (ω_i × r_i)`` with
    ``r_i = o_i − o_{i-1}`` fixed in link ``i``. Joint arrays of shape ``(n, 6)`` give every
    field with a leading axis ``n``.
    """
    frames = joint_frames(q_rad, dh)
    axes = frames[..., :6, :3, 2]
    origins = frames[..., :3, 3]
    spin = axes * np.asarray(qd_radps, dtype=float)[..., None]
    omega = np.cumsum(spin, axis=-2)
    alpha = np.cumsum(axes * np.asarray(qdd_radps2, dtype=float)[..., None]
                      + _cross(omega - spin, spin), axis=-2)
    r = origins[..., 1:, :] - origins[..., :-1, :]
    omega_r = _cross(omega, r)
    velocity = omega_r.sum(axis=-2)
    acceleration = (_cross(alpha, r) + _cross(omega, omega_r)).sum(axis=-2)
    return FlangeMotion(frames[..., 6, :, :], omega[..., 5, :], alpha[..., 5, :], velocity,
                        acceleration)


def points_on_flange(motion: FlangeMotion, points_flange_m: np.ndarray) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and accelerations in ``robot_base`` of points fixed on the flange.

    Rigid-body transport from the flange origin: with ``r = R p_flange``,
    ``v = v_o + ω × r`` and ``a = a_o + ω̇ × r + ω × (ω × r)`` (centripetal term included).

    Parameters
    ----------
    motion : FlangeMotion
        From :func:`flange_motion`.
    points_flange_m : array of shape (n, 3)
        The points in ``tool0`` [m].

    Returns
    -------
    positions_m, velocities_mps, accelerations_mps2 : ndarray of shape (n, 3)
    """
    points = check_shape('points_flange_m', points_flange_m, (-1, 3))
    r = points @ motion.pose[:3, :3].T
    omega = motion.omega_radps[None, :]
    omega_r = _cross(omega, r)
    return (motion.pose[:3, 3] + r, motion.velocity_mps + omega_r,
            motion.acceleration_mps2 + _cross(motion.alpha_radps2[None, :], r)
            + _cross(omega, omega_r))


def nominal_dh(params: RobotParams) -> DhTable:
    """The nominal DH table (what the controller and the estimators believe)."""
    return DhTable(np.array(params.dh_a_m), np.array(params.dh_d_m),
                   np.array(params.dh_alpha_rad), np.array(params.dh_theta_offset_rad))


def true_dh(params: RobotParams) -> DhTable:
    """The true DH table: nominal plus the injected calibration errors."""
    return DhTable(np.add(params.dh_a_m, params.error_a_m),
                   np.add(params.dh_d_m, params.error_d_m),
                   np.add(params.dh_alpha_rad, params.error_alpha_rad),
                   np.add(params.dh_theta_offset_rad, params.error_theta_rad))


@lru_cache(maxsize=16)
def kinematic_model(params: RobotParams, true: bool) -> KinematicModel:
    """The true (``true=True``) or nominal kinematic model of ``params`` (cached)."""
    return KinematicModel(
        dh=true_dh(params) if true else nominal_dh(params),
        tracker_base=_frozen(pose_from_xyz_rpy(params.base_position_m, params.base_rpy_rad)),
        smr_in_flange_h=_frozen((*params.flange_to_smr_m, 1.0)),
        flange_imu=_frozen(pose_from_xyz_rpy(params.flange_to_imu_m,
                                             params.flange_to_imu_rpy_rad)))


def flange_pose_tracker(params: RobotParams, q_rad: np.ndarray, true: bool = True) -> np.ndarray:
    """Pose of ``tool0`` in ``tracker`` at joint angles ``q_rad`` (4×4)."""
    model = kinematic_model(params, true)
    return model.tracker_base @ forward_kinematics(q_rad, model.dh)


def smr_position_tracker(params: RobotParams, q_rad: np.ndarray, true: bool = True) -> np.ndarray:
    """SMR centre in ``tracker`` [m] at joint angles ``q_rad`` (3,)."""
    model = kinematic_model(params, true)
    t0, t1, t2, t3, t4, t5 = link_transforms(q_rad, model.dh)
    p_frame5 = t5 @ model.smr_in_flange_h
    return (model.tracker_base @ (t0 @ (t1 @ (t2 @ (t3 @ (t4 @ p_frame5))))))[:3]


def smr_jacobian_tracker(params: RobotParams, q_rad: np.ndarray, true: bool = False) -> np.ndarray:
    """``∂p_smr/∂q`` in ``tracker`` [m/rad] (3×6), the geometric Jacobian's linear part.

    Column ``i`` is ``z_{i-1} × (p − o_{i-1})``: joint ``i`` turns the SMR about its axis.
    """
    model = kinematic_model(params, true)
    frames = joint_frames(q_rad, model.dh)
    p_base = (frames[6] @ model.smr_in_flange_h)[:3]
    columns = _cross(frames[:6, :3, 2], p_base - frames[:6, :3, 3])
    return model.tracker_base[:3, :3] @ columns.T
