"""Quaternion helpers against scipy's Rotation (an independent implementation)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trackerpose_ros.core.quaternion import (
    cross,
    matrix_from_rotvec,
    matrix_from_rpy,
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    skew,
)

ROTATIONS = Rotation.random(20, random_state=7)


def test_to_matrix_matches_scipy():
    for rot in ROTATIONS:
        np.testing.assert_allclose(quat_to_matrix(rot.as_quat()), rot.as_matrix(), atol=1e-14)


def test_product_composes_like_rotation_matrices():
    for a, b in zip(ROTATIONS[:10], ROTATIONS[10:], strict=True):
        product = quat_multiply(a.as_quat(), b.as_quat())
        np.testing.assert_allclose(quat_to_matrix(product), (a * b).as_matrix(), atol=1e-14)


def test_conjugate_is_the_inverse_rotation():
    for rot in ROTATIONS:
        q = rot.as_quat()
        np.testing.assert_allclose(quat_multiply(q, quat_conjugate(q)), [0, 0, 0, 1],
                                   atol=1e-15)


@pytest.mark.parametrize('angle_rad', [0.0, 1e-12, 1e-9, 1e-6, 0.3, 2.0, np.pi - 1e-6])
def test_exp_and_log_match_scipy_rotation_vectors(angle_rad):
    axis = np.array([0.36, -0.48, 0.8])
    rotvec = angle_rad * axis
    q = quat_exp(rotvec)
    np.testing.assert_allclose(quat_to_matrix(q), Rotation.from_rotvec(rotvec).as_matrix(),
                               atol=1e-15)
    np.testing.assert_allclose(quat_log(q), rotvec, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(quat_log(-q), rotvec, rtol=1e-12, atol=1e-20)


def test_skew_and_cross_match_numpy_cross():
    rng = np.random.default_rng(3)
    for _ in range(10):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-15)
        np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-15)


def test_normalize_gives_unit_norm_and_keeps_direction():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    unit = quat_normalize(q)
    np.testing.assert_allclose(np.linalg.norm(unit), 1.0, rtol=1e-15)
    np.testing.assert_allclose(unit * np.linalg.norm(q), q, rtol=1e-15)


@pytest.mark.parametrize('scale_rad', [0.0, 1e-9, 1e-4, 0.5, 3.0])
def test_matrix_from_rotvec_matches_scipy(scale_rad):
    for rotvec in np.random.default_rng(3).normal(size=(20, 3)) * scale_rad:
        np.testing.assert_allclose(matrix_from_rotvec(rotvec),
                                   Rotation.from_rotvec(rotvec).as_matrix(), atol=2e-15)


def test_matrix_from_rpy_is_fixed_axis_xyz_as_urdf_and_scipy():
    for rpy in np.random.default_rng(4).uniform(-np.pi, np.pi, size=(50, 3)):
        np.testing.assert_allclose(matrix_from_rpy(rpy),
                                   Rotation.from_euler('xyz', rpy).as_matrix(), atol=2e-15)
    # URDF: roll about x first (y -> z), then pitch about the fixed y (z -> x): y goes to x.
    np.testing.assert_allclose(matrix_from_rpy([np.pi / 2, np.pi / 2, 0.0]) @ [0.0, 1.0, 0.0],
                               [1.0, 0.0, 0.0], atol=1e-15)


def test_quat_from_matrix_equals_scipy_including_sign_and_half_turns():
    matrices = [*ROTATIONS.as_matrix(), np.eye(3), np.diag([1.0, -1.0, -1.0]),
                np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for m in matrices:
        np.testing.assert_allclose(quat_from_matrix(m), Rotation.from_matrix(m).as_quat(),
                                   atol=1e-15)
        np.testing.assert_allclose(quat_to_matrix(quat_from_matrix(m)), m, atol=1e-14)
