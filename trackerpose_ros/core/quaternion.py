"""Unit quaternions and small rotations for the fusion filter.

Quaternions are scalar-last ``[x, y, z, w]`` (ROS ``geometry_msgs/Quaternion`` and scipy's
``Rotation.as_quat`` order) and represent the rotation of a child frame in a parent frame:
``v_parent = R(q) v_child``. The Hamilton product composes them like matrices,
``R(q1 ⊗ q2) = R(q1) R(q2)``. Written for single 3-vectors and quaternions (no scipy
``Rotation`` objects): the filter calls these thousands of times per second.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

# Below this rotation angle [rad] the series forms avoid dividing by the angle.
SMALL_ANGLE_RAD = 1e-8


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v]×`` with ``[v]× u = v × u``."""
    x, y, z = v.tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` of two 3-vectors (``numpy.cross`` is several times slower for one pair)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 ⊗ q2`` of scalar-last quaternions."""
    x1, y1, z1, w1 = q1.tolist()
    x2, y2, z2, w2 = q2.tolist()
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                     w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse rotation of a unit quaternion."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R(q)`` of a unit quaternion."""
    x, y, z, w = q.tolist()
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def quat_exp(rotvec_rad: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``θ n`` (angle ``θ`` about unit axis ``n``)."""
    x, y, z = rotvec_rad.tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    s = 0.5 - angle * angle / 48.0 if angle < SMALL_ANGLE_RAD else math.sin(0.5 * angle) / angle
    return np.array([s * x, s * y, s * z, math.cos(0.5 * angle)])


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a unit quaternion, angle in [0, π]."""
    w = q[3]
    v = q[:3] if w >= 0.0 else -q[:3]
    w = abs(w)
    norm_v = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if norm_v < SMALL_ANGLE_RAD:
        return 2.0 * v / w
    return 2.0 * math.atan2(norm_v, w) / norm_v * v


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """``q`` scaled to unit norm."""
    x, y, z, w = q.tolist()
    return q / math.sqrt(x * x + y * y + z * z + w * w)


def matrix_from_rotvec(rotvec_rad: ArrayLike) -> np.ndarray:
    """Rotation matrix of the rotation vector ``θ n`` [rad] (scipy ``Rotation.from_rotvec``)."""
    return quat_to_matrix(quat_exp(np.asarray(rotvec_rad, dtype=float)))


def matrix_from_rpy(rpy_rad: np.ndarray) -> np.ndarray:
    """Rotation matrix of URDF roll–pitch–yaw angles [rad]: about the fixed x, y, z axes in that
    order, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (scipy ``Rotation.from_euler('xyz', …)``)."""
    roll, pitch, yaw = np.asarray(rpy_rad, dtype=float).tolist()
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def quat_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[x, y, z, w]`` of a rotation matrix (scipy ``Rotation.from_matrix``).

    Shepperd's method (J. Guidance and Control 1(3), 1978) as scipy applies it: the largest of
    ``1 + trace`` and ``1 − trace + 2 m_ii`` sets which component is taken from the diagonal,
    the others come from the off-diagonal sums and differences, then the result is normalised
    (the same sign as scipy's: that component positive).
    """
    m = np.asarray(rotation, dtype=float).tolist()
    trace = m[0][0] + m[1][1] + m[2][2]
    decision = [m[0][0], m[1][1], m[2][2], trace]
    choice = decision.index(max(decision))
    if choice == 3:
        q = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1], 1.0 + trace]
    else:
        i = choice
        j, k = (i + 1) % 3, (i + 2) % 3
        q = [0.0, 0.0, 0.0, m[k][j] - m[j][k]]
        q[i] = 1.0 - trace + 2.0 * m[i][i]
        q[j] = m[j][i] + m[i][j]
        q[k] = m[k][i] + m[i][k]
    return quat_normalize(np.array(q))
