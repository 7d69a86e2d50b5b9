"""Visibility limits of a laser tracker: when the beam can reach, and keep, the SMR.

The tracker sees the SMR only while all of these hold (each limit a parameter):

- **Range**: the SMR centre is between ``min_range_m`` and ``max_range_m`` from the gimbal.
- **Acceptance (incidence) angle**: the beam enters the SMR within ``acceptance_angle_rad`` of
  its axis (the direction its opening faces); beyond it the corner cube returns no light. A
  catalogue reflector (``errors.reflector``, ``core.reflectors``) narrows the limit to its own
  acceptance angle (:func:`with_reflector`).
- **Tracking speed and acceleration**: the SMR's velocity and acceleration across the line of
  sight (the lateral components) stay within what the tracking loop can follow; beyond either
  limit lock is lost (``speed_exceeded``), above ``speed_warning_fraction`` of it the tracker
  warns (``speed_warning``).

Occlusion by obstacles and scheduled beam blocks are the scenario's (``Scenario.beam_blocked``);
they reach the tracker as a PSD without return.

The lateral motion comes from the target positions the tracker samples at its triggers
(:class:`TargetMotion`, backward differences), so it needs no extra model of the robot.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import ArrayLike

from trackerpose_ros.core.params import param, validate

STANDARD_GRAVITY_MPS2 = 9.80665


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class VisibilityParams:
    """When the tracker sees the SMR (YAML prefix ``visibility.`` of ``tracker_head``)."""

    # A 1.5-inch SMR returns the beam within ±30° of its axis (Leica/FARO 1.5" SMR data
    # sheets; the same figure core/pose_sets.py plans the calibration poses with).
    acceptance_angle_rad: float = param(math.radians(30.0), 'SMR acceptance half-angle: largest '
                                        'angle between the beam and the SMR axis (a catalogue '
                                        'reflector narrows it to its own)', 'rad',
                                        low=0.0, high=math.pi)
    # The SMR sits in a nest on tool0 opening along its z axis (core/pose_sets.py); on the
    # default trajectory that axis stays within 0.3–11.3° of the line to the tracker.
    smr_axis_flange: tuple = param((0.0, 0.0, 1.0), 'direction the SMR opening faces, in tool0 '
                                   '(normalised)', '', low=-1.0, high=1.0, length=3)
    # FARO Vantage E calibration certificate, rated conditions: distance min 0.1 m, max 35 m.
    min_range_m: float = param(0.1, 'least SMR distance the tracker measures', 'm',
                               low=0.0, high=1000.0)
    max_range_m: float = param(35.0, 'largest SMR distance the tracker measures', 'm',
                               low=0.0, high=1000.0)
    # Tracking limits of current trackers, as their data sheets give them (FARO Vantage:
    # lateral target speed 4 m/s, acceleration 2 g).
    max_lateral_speed_mps: float = param(4.0, 'largest SMR speed across the line of sight the '
                                         'tracking loop follows', 'm/s', low=1e-6, high=1000.0)
    max_lateral_acceleration_mps2: float = param(2.0 * STANDARD_GRAVITY_MPS2, 'largest SMR '
                                                 'acceleration across the line of sight the '
                                                 'tracking loop follows', 'm/s^2',
                                                 low=1e-6, high=1e5)
    # Assumed: the tracker warns from 80 % of a tracking limit on.
    speed_warning_fraction: float = param(0.8, 'fraction of a tracking limit above which the '
                                          'sample carries a speed warning', '', low=0.0,
                                          high=1.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.max_range_m <= self.min_range_m:
            raise ValueError(f'max_range_m [m] = {self.max_range_m!r} must exceed min_range_m '
                             f'= {self.min_range_m!r}')
        if math.hypot(*self.smr_axis_flange) < 1e-9:
            raise ValueError('smr_axis_flange must not be the zero vector')


def with_reflector(params: VisibilityParams, acceptance_half_angle_rad: float
                   ) -> VisibilityParams:
    """``params`` with the acceptance angle limited by the reflector's own: the smaller of the
    two (the ``ideal`` reflector, π, leaves it unchanged)."""
    if acceptance_half_angle_rad >= params.acceptance_angle_rad:
        return params
    return dataclasses.replace(params, acceptance_angle_rad=float(acceptance_half_angle_rad))


class VisibilityCheck(NamedTuple):
    """What the visibility limits say about one sample."""

    distance_m: float
    incidence_rad: float
    lateral_speed_mps: float
    lateral_acceleration_mps2: float
    in_range: bool
    facing: bool
    speed_warning: bool
    speed_exceeded: bool

    @property
    def on_target(self) -> bool:
        """The geometry lets the beam return (range and acceptance angle)."""
        return self.in_range and self.facing


# A sample taken without motion history, in range and facing the tracker.
VISIBLE = VisibilityCheck(math.nan, 0.0, 0.0, 0.0, True, True, False, False)


Vector = tuple[float, float, float]


def _vector(name: str, value: ArrayLike) -> Vector:
    """A 3-vector as floats, shape-checked as ``check_shape`` does: the checks below run per
    trigger, and scalar arithmetic on three floats is several times faster than numpy on arrays
    this small."""
    if type(value) is tuple and len(value) == 3:
        return value  # already three numbers (TargetMotion's output)
    array = np.asarray(value, dtype=float)
    if array.shape != (3,):
        raise ValueError(f'{name} must have shape (3,), got {array.shape}')
    return tuple(array.tolist())


def _dot(u: Vector, v: Vector) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _lateral(vector: Vector, line_of_sight: Vector) -> float:
    """Length of the part of ``vector`` perpendicular to the unit vector ``line_of_sight``."""
    along = _dot(vector, line_of_sight)
    return math.sqrt(max(_dot(vector, vector) - along * along, 0.0))


def _incidence_rad(p_smr_m: Vector, smr_axis: Vector) -> float:
    cosine = -_dot(p_smr_m, smr_axis) / math.sqrt(_dot(p_smr_m, p_smr_m)
                                                   * _dot(smr_axis, smr_axis))
    return math.acos(min(1.0, max(-1.0, cosine)))


def incidence_angle_rad(p_smr_m: np.ndarray, smr_axis: np.ndarray) -> float:
    """Angle between the SMR axis and the line from the SMR to the tracker (at the origin)."""
    return _incidence_rad(_vector('p_smr_m', p_smr_m), _vector('smr_axis', smr_axis))


def check_visibility(params: VisibilityParams, p_smr_m: ArrayLike, velocity_mps: ArrayLike,
                     acceleration_mps2: ArrayLike, smr_axis: ArrayLike) -> VisibilityCheck:
    """Apply the range, acceptance and tracking limits to one sample of the SMR.

    Parameters
    ----------
    params : VisibilityParams
        The limits.
    p_smr_m : array_like (3,)
        SMR centre in the tracker frame [m] (the gimbal at the origin).
    velocity_mps, acceleration_mps2 : array_like (3,)
        Its velocity [m/s] and acceleration [m/s²] in the tracker frame.
    smr_axis : array_like (3,)
        Direction its opening faces, in the tracker frame (any length).
    """
    p = _vector('p_smr_m', p_smr_m)
    distance_m = math.sqrt(_dot(p, p))
    line_of_sight = (p[0] / distance_m, p[1] / distance_m, p[2] / distance_m)
    speed = _lateral(_vector('velocity_mps', velocity_mps), line_of_sight)
    accel = _lateral(_vector('acceleration_mps2', acceleration_mps2), line_of_sight)
    incidence = _incidence_rad(p, _vector('smr_axis', smr_axis))
    ratio = max(speed / params.max_lateral_speed_mps, accel / params.max_lateral_acceleration_mps2)
    if math.isnan(ratio) or math.isnan(speed) or math.isnan(accel):
        ratio = math.inf  # motion unknown: not a sample to trust
    return VisibilityCheck(
        distance_m=distance_m, incidence_rad=incidence, lateral_speed_mps=speed,
        lateral_acceleration_mps2=accel,
        in_range=params.min_range_m <= distance_m <= params.max_range_m,
        facing=incidence <= params.acceptance_angle_rad,
        speed_warning=params.speed_warning_fraction < ratio <= 1.0,
        speed_exceeded=ratio > 1.0)


class TargetMotion:
    """Velocity and acceleration of the target from its positions at successive triggers.

    Backward differences: ``v_k = (p_k − p_{k−1}) / dt_k`` and ``a_k = (v_k − v_{k−1}) / dt_k``.
    Until two positions (three for the acceleration) have been seen, the missing quantity is zero.
    Vectors are tuples of three floats (the per-trigger path).
    """

    def __init__(self) -> None:
        self._position: Vector | None = None
        self._velocity: Vector | None = None

    def update(self, p_m: ArrayLike, dt_s: float) -> tuple[Vector, Vector]:
        """``(velocity_mps, acceleration_mps2)`` at the new position ``p_m``, ``dt_s`` after the
        previous one (``dt_s <= 0`` restarts the history)."""
        p = _vector('p_m', p_m)
        velocity = acceleration = (0.0, 0.0, 0.0)
        if dt_s > 0.0 and self._position is not None:
            (x, y, z), (x0, y0, z0) = p, self._position
            velocity = ((x - x0) / dt_s, (y - y0) / dt_s, (z - z0) / dt_s)
            if self._velocity is not None:
                (vx, vy, vz), (vx0, vy0, vz0) = velocity, self._velocity
                acceleration = ((vx - vx0) / dt_s, (vy - vy0) / dt_s, (vz - vz0) / dt_s)
            self._velocity = velocity
        else:
            self._velocity = None
        self._position = p
        return velocity, acceleration
