"""Spherical coordinates of the tracker and the geometry of the beam around its axis.

Convention (CONTRACT.md): azimuth ``az`` in the tracker x–y plane from +x towards +y, elevation
``el`` from the x–y plane towards +z; ``x = L cos(el) cos(az)``, ``y = L cos(el) sin(az)``,
``z = L sin(el)``.

Beam basis at pointing ``(az, el)``: ``b`` along the beam, ``h`` towards increasing azimuth and
``v`` towards increasing elevation; ``(b, h, v)`` is orthonormal. The *lateral offset* of a point
``p`` (the SMR centre) from the beam axis is ``d = (p·h, p·v)`` [m]. A retroreflector returns the
beam parallel and displaced by ``2 d``, so the PSD sees the spot at ``2 d`` times the receiver
optics gain: PSD ``x`` runs along ``h`` and PSD ``y`` along ``v``.
"""

from __future__ import annotations

import math

import numpy as np

from trackerpose_ros.core.params import check_shape


def spherical_to_cartesian(distance_m: float | np.ndarray, azimuth_rad: float | np.ndarray,
                           elevation_rad: float | np.ndarray) -> np.ndarray:
    """Point ``(x, y, z)`` [m] in the tracker frame from ``(L, az, el)`` (floats, or arrays
    broadcast together: then the first axis is x, y, z)."""
    ce = np.cos(elevation_rad)
    return np.array([distance_m * ce * np.cos(azimuth_rad),
                     distance_m * ce * np.sin(azimuth_rad),
                     distance_m * np.sin(elevation_rad)])


# The per-trigger geometry below works on Python floats (``math``): for three numbers that is
# several times faster than numpy, and the rig calls it for every sample.


def cartesian_to_spherical(p_m: np.ndarray) -> np.ndarray:
    """``(L [m], az [rad], el [rad])`` of a point in the tracker frame; ``az`` in (-π, π]."""
    x, y, z = check_shape('p_m', p_m, (3,)).tolist()
    return np.array(spherical_of(x, y, z))


def spherical_of(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """:func:`cartesian_to_spherical` on three floats (the per-trigger path)."""
    horizontal = math.hypot(x_m, y_m)
    return (math.sqrt(x_m * x_m + y_m * y_m + z_m * z_m), math.atan2(y_m, x_m),
            math.atan2(z_m, horizontal))


def spherical_jacobian(distance_m: float, azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """``∂(x, y, z)/∂(L, az, el)`` (3×3), for propagating range and angle noise to a point."""
    ca, sa = np.cos(azimuth_rad), np.sin(azimuth_rad)
    ce, se = np.cos(elevation_rad), np.sin(elevation_rad)
    return np.array([
        [ce * ca, -distance_m * ce * sa, -distance_m * se * ca],
        [ce * sa, distance_m * ce * ca, -distance_m * se * sa],
        [se, 0.0, distance_m * ce],
    ])


def point_covariance(distance_m: float, azimuth_rad: float, elevation_rad: float,
                     sigma_distance_m: float, sigma_azimuth_rad: float,
                     sigma_elevation_rad: float) -> np.ndarray:
    """Covariance [m²] of a tracker point from independent range and angle noise (first order)."""
    jac = spherical_jacobian(distance_m, azimuth_rad, elevation_rad)
    spherical_cov = np.diag([sigma_distance_m ** 2, sigma_azimuth_rad ** 2,
                             sigma_elevation_rad ** 2])
    return jac @ spherical_cov @ jac.T


def beam_basis(azimuth_rad: float, elevation_rad: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    """Unit vectors ``(b, h, v)``: beam direction, increasing azimuth, increasing elevation."""
    ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
    ce, se = math.cos(elevation_rad), math.sin(elevation_rad)
    b = np.array([ce * ca, ce * sa, se])
    h = np.array([-sa, ca, 0.0])
    v = np.array([-se * ca, -se * sa, ce])
    return b, h, v


def lateral_offset_m(p_m: np.ndarray, azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """Offset ``(d_h, d_v)`` [m] of point ``p_m`` from the beam axis pointed at ``(az, el)``."""
    return np.array(lateral_offset_hv(p_m, azimuth_rad, elevation_rad))


def lateral_offset_hv(p_m: np.ndarray, azimuth_rad: float, elevation_rad: float
                      ) -> tuple[float, float]:
    """:func:`lateral_offset_m` as two floats ``(d_h, d_v)`` [m]."""
    x, y, z = check_shape('p_m', p_m, (3,)).tolist()
    ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
    ce, se = math.cos(elevation_rad), math.sin(elevation_rad)
    return -sa * x + ca * y, -se * ca * x - se * sa * y + ce * z


def direction_from_offset(azimuth_rad: float, elevation_rad: float, offset_m: np.ndarray,
                          distance_m: float) -> tuple[float, float]:
    """Direction ``(az, el)`` of the point at ``distance_m`` whose lateral offset is ``offset_m``.

    The exact inverse of :func:`lateral_offset_m` for a point in front of the tracker: this is how
    the tracker corrects its encoder angles by the PSD reading.
    """
    dh, dv = check_shape('offset_m', offset_m, (2,)).tolist()
    return direction_from_offset_hv(azimuth_rad, elevation_rad, dh, dv, distance_m)


def direction_from_offset_hv(azimuth_rad: float, elevation_rad: float, offset_h_m: float,
                             offset_v_m: float, distance_m: float) -> tuple[float, float]:
    """:func:`direction_from_offset` with the offset as two floats ``(d_h, d_v)`` [m]."""
    dh, dv = offset_h_m, offset_v_m
    ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
    ce, se = math.cos(elevation_rad), math.sin(elevation_rad)
    along = math.sqrt(max(distance_m * distance_m - (dh * dh + dv * dv), 0.0))
    # p = along·b + dh·h + dv·v with the basis of beam_basis
    x = along * ce * ca - dh * sa - dv * se * ca
    y = along * ce * sa + dh * ca - dv * se * sa
    z = along * se + dv * ce
    return math.atan2(y, x), math.atan2(z, math.hypot(x, y))
