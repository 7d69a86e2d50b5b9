"""Moving obstacles in the workspace: spheres and capped cylinders at constant velocity.

Obstacle ``i`` has its centre at ``c_i(τ) = start_position_i + velocity_i · τ`` in ``tracker``
(scenario time ``τ``). A sphere has a radius; a capped cylinder a radius, a unit axis ``u`` and a
length ``2 h``. Both are convex, which the path adjustment relies on
(:mod:`trackerpose_ros.core.path_adjustment`).

Two questions are answered here:

* how far a point is from each obstacle surface (:func:`signed_distance_m`, negative inside) and
  in which direction the distance grows fastest (the outward normal);
* whether the laser beam, the segment from the tracker (origin of ``tracker``) to the SMR centre,
  passes through an obstacle (:func:`beam_blocked_by_obstacles`). The beam has a radius ``r``: it
  counts as blocked when its axis meets the obstacle grown by ``r`` (a sphere's radius plus ``r``;
  a cylinder's radius and half-length plus ``r``, which is exact on the mantle and the caps and
  conservative by at most ``(√2 − 1) r`` at the rim).

Distance of a point ``p`` to a capped cylinder (centre ``c``, axis ``u``, radius ``R``, half-length
``h``), with ``a = (p − c)·u`` and ``ρ = |(p − c) − a u|``: ``e_ρ = ρ − R`` and ``e_a = |a| − h``;
outside it is ``√(max(e_ρ, 0)² + max(e_a, 0)²)``, inside ``max(e_ρ, e_a)`` (the usual signed
distance of a capped cylinder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_shape, param, validate

KINDS = ('sphere', 'cylinder')
# Below this the direction from a centre or an axis is undefined; a fixed fallback is used.
_TINY_M = 1e-12


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class ObstacleParams:
    """Moving obstacles (the ``obstacles.`` group of the scenario; empty = none).

    Every list has one entry (or one ``[x, y, z]`` triple) per obstacle, in the order of ``kinds``.
    """

    kinds: tuple = param((), 'shape of each obstacle: sphere or cylinder', element=str)
    start_position_m: tuple = param((), 'flat [x, y, z] per obstacle: centre in tracker at '
                                    'scenario time 0', 'm', element=float)
    velocity_mps: tuple = param((), 'flat [vx, vy, vz] per obstacle: constant velocity in '
                                'tracker', 'm/s', element=float)
    radius_m: tuple = param((), 'radius per obstacle', 'm', low=1e-3, high=10.0, element=float)
    axis: tuple = param((), 'flat [ax, ay, az] per obstacle: cylinder axis direction (normalised; '
                        'ignored for spheres)', '', element=float)
    length_m: tuple = param((), 'cylinder length along its axis per obstacle (ignored for '
                            'spheres)', 'm', low=0.0, high=100.0, element=float)
    # A tracker beam is a few millimetres wide (He–Ne beams of laser trackers: ≈4–5 mm diameter,
    # assumed); below that a grazing obstacle clips only part of it.
    beam_radius_m: float = param(0.0025, 'radius of the laser beam for occlusion', 'm',
                                 low=0.0, high=0.1)

    def __post_init__(self) -> None:
        validate(self)
        n = len(self.kinds)
        bad = [k for k in self.kinds if k not in KINDS]
        if bad:
            raise ValueError(f'kinds = {list(self.kinds)}: each must be one of {", ".join(KINDS)}')
        for name, per in (('start_position_m', 3), ('velocity_mps', 3), ('radius_m', 1),
                          ('axis', 3), ('length_m', 1)):
            if len(getattr(self, name)) != per * n:
                raise ValueError(f'{name} must have {per * n} values ({per} per obstacle, '
                                 f'{n} obstacles in kinds), got {len(getattr(self, name))}')
        for i, kind in enumerate(self.kinds):
            if kind == 'cylinder' and (math.hypot(*self.axis[3 * i:3 * i + 3]) < 1e-9
                                       or self.length_m[i] <= 0.0):
                raise ValueError(f'obstacle {i} (cylinder) needs a non-zero axis and '
                                 f'length_m [m] > 0')


class ObstacleArrays(NamedTuple):
    """The obstacles as arrays (n obstacles)."""

    cylinder: np.ndarray        # (n,) bool: capped cylinder (else sphere)
    start_m: np.ndarray         # (n, 3) centre at τ = 0
    velocity_mps: np.ndarray    # (n, 3)
    radius_m: np.ndarray        # (n,)
    axis: np.ndarray            # (n, 3) unit axis (spheres: +z, unused)
    half_length_m: np.ndarray   # (n,)
    fallback: np.ndarray        # (n, 3) unit normal where the direction is undefined


@lru_cache(maxsize=16)
def obstacle_arrays(params: ObstacleParams) -> ObstacleArrays:
    """The obstacles of ``params`` as arrays (built once per params)."""
    n = len(params.kinds)
    cylinder = np.array([k == 'cylinder' for k in params.kinds], dtype=bool)
    axis = np.array(params.axis, dtype=float).reshape(n, 3)
    axis[~cylinder] = (0.0, 0.0, 1.0)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.where(cylinder, 0.5 * np.array(params.length_m, dtype=float), 0.0)
    # Spheres: +z. Cylinders: perpendicular to the axis, from the coordinate axis least aligned.
    least = np.eye(3)[np.argmin(np.abs(axis), axis=1)].reshape(n, 3)
    fallback = np.where(cylinder[:, None], np.cross(axis, least), axis)
    fallback /= np.linalg.norm(fallback, axis=1, keepdims=True)
    return ObstacleArrays(cylinder, np.array(params.start_position_m, float).reshape(n, 3),
                          np.array(params.velocity_mps, float).reshape(n, 3),
                          np.array(params.radius_m, float), axis, half, fallback)


def obstacle_centres_m(params: ObstacleParams, tau_s: float | np.ndarray) -> np.ndarray:
    """Centres [m] at ``tau_s`` [s]: ``(n, 3)`` for a scalar, ``(m, n, 3)`` for ``(m,)`` times."""
    arrays = obstacle_arrays(params)
    tau = np.asarray(tau_s, dtype=float)[..., None, None]
    return arrays.start_m + arrays.velocity_mps * tau


def signed_distance_m(params: ObstacleParams, points_m: np.ndarray,
                      tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points to every obstacle surface, and the outward normals.

    Parameters
    ----------
    params : ObstacleParams
        The obstacles.
    points_m : ndarray (m, 3)
        Points in ``tracker`` [m].
    tau_s : ndarray (m,)
        Scenario time of each point [s] (where the obstacles are).

    Returns
    -------
    distance_m : ndarray (m, n)
        Distance to the surface, negative inside [m].
    normal : ndarray (m, n, 3)
        Unit gradient of the distance: the direction from the nearest surface point towards the
        point (outside), or of the nearest face (inside). Where it is undefined (a point on a
        sphere's centre or a cylinder's axis) a fixed direction is used: ``+z`` for a sphere, a
        direction perpendicular to the axis for a cylinder.
    """
    p = check_shape('points_m', points_m, (-1, 3))
    tau = check_shape('tau_s', tau_s, (p.shape[0],))
    arrays = obstacle_arrays(params)
    rel = p[:, None, :] - obstacle_centres_m(params, tau)             # (m, n, 3)
    along = np.einsum('mnk,nk->mn', rel, arrays.axis)                  # a
    radial = np.where(arrays.cylinder, 1.0, 0.0)[:, None] * arrays.axis
    # Spheres measure the full offset, cylinders the part perpendicular to the axis.
    perp = rel - along[..., None] * radial                             # (m, n, 3)
    rho = np.linalg.norm(perp, axis=2)
    safe = rho > _TINY_M
    e_perp = np.where(safe[..., None], perp / np.where(safe, rho, 1.0)[..., None],
                      arrays.fallback)
    e_rho = rho - arrays.radius_m
    e_axis = np.where(arrays.cylinder, np.abs(along) - arrays.half_length_m, -np.inf)
    sign_axis = np.where(along >= 0.0, 1.0, -1.0)[..., None] * arrays.axis
    out_rho, out_axis = np.maximum(e_rho, 0.0), np.maximum(e_axis, 0.0)
    outside = np.hypot(out_rho, out_axis)
    inside = np.maximum(e_rho, e_axis)
    distance = np.where((e_rho > 0.0) | (e_axis > 0.0), outside, inside)
    grad_out = (out_rho[..., None] * e_perp + out_axis[..., None] * sign_axis) \
        / np.maximum(outside, _TINY_M)[..., None]
    grad_in = np.where((e_rho >= e_axis)[..., None], e_perp, sign_axis)
    normal = np.where(((e_rho > 0.0) | (e_axis > 0.0))[..., None], grad_out, grad_in)
    return distance, normal


@lru_cache(maxsize=16)
def _obstacle_lists(params: ObstacleParams) -> list[tuple]:
    """Per obstacle: start, velocity, axis, radius, half-length, is-cylinder (plain floats)."""
    arrays = obstacle_arrays(params)
    return list(zip(arrays.start_m.tolist(), arrays.velocity_mps.tolist(), arrays.axis.tolist(),
                    arrays.radius_m.tolist(), arrays.half_length_m.tolist(),
                    arrays.cylinder.tolist(), strict=True))


def _interval_hit(lo: float, hi: float, a0: float, a1: float, bound: float) -> tuple[float, float]:
    """Narrow ``[lo, hi]`` to the ``t`` where ``|a0 + a1 t| ≤ bound``."""
    if abs(a1) < _TINY_M:
        return (lo, hi) if abs(a0) <= bound else (1.0, 0.0)
    t0, t1 = (-bound - a0) / a1, (bound - a0) / a1
    return max(lo, min(t0, t1)), min(hi, max(t0, t1))


def segment_hits(params: ObstacleParams, start_m: np.ndarray, end_m: np.ndarray, tau_s: float,
                 grow_m: float = 0.0) -> list[bool]:
    """Whether the segment ``start → end`` meets each obstacle grown by ``grow_m`` at ``tau_s``.

    Sphere: the closest point of the segment to the centre is within ``R + grow``. Cylinder: the
    parameter intervals on which the segment is within the grown radius of the axis (a
    quadratic) and within the grown half-length along it (linear) overlap inside ``[0, 1]``.
    """
    a = check_shape('start_m', start_m, (3,)).tolist()
    d = (check_shape('end_m', end_m, (3,)) - np.asarray(a)).tolist()
    hits = []
    for start, velocity, axis, radius, half, cyl in _obstacle_lists(params):
        w = [a[i] - start[i] - velocity[i] * tau_s for i in range(3)]
        r = radius + grow_m
        if not cyl:
            dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            t = 0.0 if dd == 0.0 else min(max(-(w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / dd,
                                              0.0), 1.0)
            gap = [w[i] + t * d[i] for i in range(3)]
            hits.append(gap[0] ** 2 + gap[1] ** 2 + gap[2] ** 2 <= r * r)
            continue
        a0 = w[0] * axis[0] + w[1] * axis[1] + w[2] * axis[2]
        a1 = d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2]
        lo, hi = _interval_hit(0.0, 1.0, a0, a1, half + grow_m)
        wp = [w[i] - a0 * axis[i] for i in range(3)]
        dp = [d[i] - a1 * axis[i] for i in range(3)]
        qa = dp[0] ** 2 + dp[1] ** 2 + dp[2] ** 2
        qb = 2.0 * (wp[0] * dp[0] + wp[1] * dp[1] + wp[2] * dp[2])
        qc = wp[0] ** 2 + wp[1] ** 2 + wp[2] ** 2 - r * r
        if qa < _TINY_M ** 2:
            hits.append(qc <= 0.0 and lo <= hi)
            continue
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            hits.append(False)
            continue
        root = math.sqrt(disc)
        hits.append(max(lo, (-qb - root) / (2.0 * qa)) <= min(hi, (-qb + root) / (2.0 * qa)))
    return hits


def beam_blocked_by_obstacles(p_smr_m: np.ndarray, obstacles: ObstacleParams,
                              tau_s: float) -> bool:
    """True when an obstacle crosses the beam from the tracker (origin) to the SMR at ``tau_s``.

    Parameters
    ----------
    p_smr_m : ndarray (3,)
        SMR centre in ``tracker`` [m].
    obstacles : ObstacleParams
        The moving obstacles (none: never blocked).
    tau_s : float
        Scenario time [s].
    """
    if not obstacles.kinds:
        return False
    return any(segment_hits(obstacles, np.zeros(3), p_smr_m, tau_s, obstacles.beam_radius_m))
