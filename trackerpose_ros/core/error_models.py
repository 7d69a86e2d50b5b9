"""Emulated systematic errors of the tracker (DESIGN.md §2, "Errors to model"; paper §4.4).

What the instrument measures is not the true SMR centre in ``tracker`` but, in its own
(instrument) frame, the apparent target:

1. **Base misalignment.** The head's base (the instrument frame) sits in ``tracker`` rotated by
   ``R_m`` (rotation vector ``base_rotation_rad``) and shifted by ``t_m``.
2. **Base vibration.** The stand moves about that pose: a translation ``v(τ)`` along
   ``vibration_direction`` and a tilt ``θ(τ)`` about ``vibration_tilt_axis``, each a sum of
   sinusoids (paper Fig. 9: 5 Hz and 12 Hz). The instrument pose in ``tracker`` is
   ``T(τ) = T_vib(τ) ∘ T_m``: ``R = R_v R_m``, ``t = R_v t_m + v``, and a point ``p`` of ``tracker``
   is ``Rᵀ (p − t)`` in the instrument frame.
3. **Target-sphere deviation.** The retroreflector's optical centre lies ``δ`` behind the sphere
   centre along the line of sight (a radial, i.e. distance, offset), drawn once per trial from the
   manufacturing distribution ``N(mean, σ)`` (paper Fig. 8) and constant within the trial, plus
   the ADM offset of the reflector type (``errors.reflector``, ``core.reflectors``). A negative
   ``sphere_deviation_sigma_m`` (the default) draws it uniformly within the type's centering
   tolerance instead (a data-sheet bound).
4. **Angle-encoder biases.** Zero offsets added to the azimuth and elevation encoder readings.
5. **Non-uniform ambient light.** The ambient light on the PSD has its centroid at
   ``c = ambient_centroid_m`` instead of the detector centre, so it pulls the spot reading towards
   it by ``c · I_a / (I_s + I_a)`` (:func:`ambient_spot_shift_m`); the PSD model spreads the
   ambient evenly, so this is the part it leaves out.

Defaults are no error at all: the apparent target is then the true SMR centre, unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import check_shape, param, validate
from trackerpose_ros.core.psd import PsdParams, ambient_current_a, signal_current_a
from trackerpose_ros.core.quaternion import matrix_from_rotvec
from trackerpose_ros.core.reflectors import REFLECTOR_NAMES, optical_offset_m, reflector


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class ErrorParams:
    """Systematic errors injected into the emulated tracker (YAML prefix ``errors.``, shared)."""

    # Zero offsets of the angle encoders; residual offsets of a few arcseconds are what the
    # two-face tests of ASME B89.4.19 find on trackers in use (set in the errors scenario).
    encoder_bias_azimuth_rad: float = param(0.0, 'azimuth angle-encoder zero offset', 'rad',
                                            low=-0.01, high=0.01)
    encoder_bias_elevation_rad: float = param(0.0, 'elevation angle-encoder zero offset', 'rad',
                                              low=-0.01, high=0.01)
    base_rotation_rad: tuple = param((0.0, 0.0, 0.0), 'rotation vector of the instrument frame '
                                     'in tracker (base misalignment)', 'rad', low=-0.1, high=0.1,
                                     length=3)
    base_translation_m: tuple = param((0.0, 0.0, 0.0), 'origin of the instrument frame in '
                                      'tracker (base misalignment)', 'm', low=-0.1, high=0.1,
                                      length=3)
    # Paper §6.2, Fig. 8: deviations concentrated in 0.02–0.04 mm, mean near 0.03 mm (set in
    # the errors scenario; DESIGN.md: N(0.03 mm, ~0.01 mm)).
    sphere_deviation_mean_m: float = param(0.0, 'mean SMR optical-centre offset along the beam '
                                           '(manufacturing distribution)', 'm',
                                           low=-1e-3, high=1e-3)
    # Negative: σ is the reflector's centering tolerance (core/reflectors.py; 0 for 'ideal').
    sphere_deviation_sigma_m: float = param(-1.0, 'standard deviation of the SMR offset over '
                                            'spheres; negative: the centering tolerance of '
                                            'reflector', 'm', low=-1.0, high=1e-3)
    reflector: str = param('ideal', 'SMR type (core/reflectors.py): its centering tolerance, '
                           'ADM offset and acceptance angle', choices=REFLECTOR_NAMES)
    # Paper §6.2, Fig. 9: dominant foundation-vibration components at 5 Hz and 12 Hz.
    vibration_frequencies_hz: tuple = param((5.0, 12.0), 'frequencies of the base-vibration '
                                            'components', 'Hz', low=0.01, high=500.0)
    vibration_amplitudes_m: tuple = param((0.0, 0.0), 'translation amplitude of each component '
                                          'along vibration_direction', 'm', low=0.0, high=0.01)
    vibration_tilt_amplitudes_rad: tuple = param((0.0, 0.0), 'tilt amplitude of each component '
                                                 'about vibration_tilt_axis', 'rad',
                                                 low=0.0, high=1e-3)
    vibration_phases_rad: tuple = param((0.0, 0.0), 'phase of each component at tau = 0', 'rad',
                                        low=-10.0, high=10.0)
    # A floor moves mostly vertically, and a tripod rocks about a horizontal axis.
    vibration_direction: tuple = param((0.0, 0.0, 1.0), 'direction of the base translation '
                                       '(normalised)', '', low=-1.0, high=1.0, length=3)
    vibration_tilt_axis: tuple = param((1.0, 0.0, 0.0), 'axis of the base tilt (normalised)', '',
                                       low=-1.0, high=1.0, length=3)
    ambient_centroid_m: tuple = param((0.0, 0.0), 'centroid of the ambient light on the PSD '
                                      '(x, y); (0, 0) = spread evenly', 'm', low=-0.01,
                                      high=0.01, length=2)

    def __post_init__(self) -> None:
        validate(self)
        n = len(self.vibration_frequencies_hz)
        for name in ('vibration_amplitudes_m', 'vibration_tilt_amplitudes_rad',
                     'vibration_phases_rad'):
            if len(getattr(self, name)) != n:
                raise ValueError(f'{name} must have one value per vibration frequency ({n}), '
                                 f'got {len(getattr(self, name))}')
        for name in ('vibration_direction', 'vibration_tilt_axis'):
            if np.linalg.norm(getattr(self, name)) < 1e-6:
                raise ValueError(f'{name} must be a non-zero vector, got '
                                 f'{list(getattr(self, name))}')


def sphere_deviation_sigma_m(params: ErrorParams) -> float:
    """σ of the sphere deviation [m]: ``sphere_deviation_sigma_m``, or when it is negative that
    of the rectangular distribution within the centering tolerance ``a`` of ``reflector``
    (``a/√3``)."""
    if params.sphere_deviation_sigma_m >= 0.0:
        return params.sphere_deviation_sigma_m
    return reflector(params.reflector).centering_tolerance_m / math.sqrt(3.0)


def sample_sphere_deviation_m(params: ErrorParams, rng: np.random.Generator) -> float:
    """One sphere's optical-centre offset [m] (once per trial): the reflector's ADM offset plus a
    deviation of ``mean`` plus, with ``sphere_deviation_sigma_m`` ≥ 0, ``N(0, σ)``; else uniform
    within ± the reflector's centering tolerance. The tolerance is a manufacturing limit, a
    bound with nothing known inside it: a rectangular distribution (GUM, JCGM 100:2008, 4.3.7),
    so no sphere exceeds its data sheet. One draw of ``rng`` either way."""
    if params.sphere_deviation_sigma_m >= 0.0:
        spread_m = params.sphere_deviation_sigma_m * rng.standard_normal()
    else:
        tolerance_m = reflector(params.reflector).centering_tolerance_m
        spread_m = tolerance_m * (2.0 * rng.random() - 1.0)
    deviation_m = params.sphere_deviation_mean_m + spread_m
    return float(optical_offset_m(reflector(params.reflector), deviation_m))


def vibration(params: ErrorParams, tau_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Base translation [m] and tilt rotation vector [rad] at ``tau_s``, each (..., 3)."""
    tau = np.asarray(tau_s, dtype=float)[..., None]
    phase = (2.0 * np.pi * np.asarray(params.vibration_frequencies_hz) * tau
             + np.asarray(params.vibration_phases_rad))
    wave = np.sin(phase)
    shift = wave @ np.asarray(params.vibration_amplitudes_m)
    tilt = wave @ np.asarray(params.vibration_tilt_amplitudes_rad)
    direction = np.asarray(params.vibration_direction) / np.linalg.norm(params.vibration_direction)
    axis = np.asarray(params.vibration_tilt_axis) / np.linalg.norm(params.vibration_tilt_axis)
    return shift[..., None] * direction, tilt[..., None] * axis


def instrument_pose(params: ErrorParams, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` of the instrument frame in ``tracker`` at ``tau_s`` (vibration ∘ misalignment)."""
    rotation_m = matrix_from_rotvec(params.base_rotation_rad)
    shift, tilt = vibration(params, tau_s)
    rotation_v = matrix_from_rotvec(tilt)
    return rotation_v @ rotation_m, rotation_v @ np.asarray(params.base_translation_m) + shift


def to_instrument(p_tracker_m: np.ndarray, rotation: np.ndarray,
                  translation_m: np.ndarray) -> np.ndarray:
    """A point of ``tracker`` in the instrument frame whose pose is ``(rotation, translation)``."""
    return rotation.T @ (check_shape('p_tracker_m', p_tracker_m, (3,)) - translation_m)


def apparent_target_m(p_instrument_m: np.ndarray, deviation_m: float) -> np.ndarray:
    """The reflector's optical centre: ``deviation_m`` further along the line of sight."""
    p = check_shape('p_instrument_m', p_instrument_m, (3,))
    return p * (1.0 + deviation_m / np.linalg.norm(p))


def ambient_spot_shift_m(illuminance_lx: float, centroid_m: np.ndarray,
                         psd: PsdParams) -> np.ndarray:
    """Spot shift [m] that makes the PSD model read ambient light centred at ``centroid_m``.

    The combined centroid of the return (``I_s`` at ``x_s``) and the ambient light (``I_a`` at
    ``c``) is ``(I_s x_s + I_a c) / (I_s + I_a)``. The PSD model spreads ``I_a`` evenly (centroid
    0) and reads ``I_s x / (I_s + I_a)`` for a spot at ``x``, so a spot placed at
    ``x_s + (I_a / I_s) c`` reads the combined centroid exactly (the split is linear in the spot
    position): the reading moves by ``c · I_a / (I_s + I_a)``. Both currents pass the
    interference filter when it is fitted.
    """
    ratio = ambient_current_a(illuminance_lx, psd) / signal_current_a(psd)
    return ratio * check_shape('centroid_m', centroid_m, (2,))


class SystematicErrors:
    """The errors of one trial: the parameters and the sphere deviation drawn from ``rng``.

    Parameters
    ----------
    params : ErrorParams
        What is injected.
    rng : numpy.random.Generator
        Draws the sphere deviation once, here (e.g. ``block_rng(seed, 'target_sphere')``).
    """

    def __init__(self, params: ErrorParams, rng: np.random.Generator) -> None:
        self.params = params
        self.sphere_deviation_m = sample_sphere_deviation_m(params, rng)
        self.encoder_bias_rad = np.array([params.encoder_bias_azimuth_rad,
                                          params.encoder_bias_elevation_rad])
        moving = any(params.vibration_amplitudes_m) or any(params.vibration_tilt_amplitudes_rad)
        self._moving = moving
        self._pose = instrument_pose(params, 0.0)
        self._pose_at: tuple[float, tuple[np.ndarray, np.ndarray]] | None = None
        self._geometric = moving or any(params.base_rotation_rad) \
            or any(params.base_translation_m)
        self._ambient = any(params.ambient_centroid_m)
        # Per-sample evaluation of the vibration without scipy's Rotation (≈30 µs a call):
        # Rodrigues about the fixed unit axis, R = I + sin θ K + (1 − cos θ) K².
        self._rotation_m = matrix_from_rotvec(params.base_rotation_rad)
        self._translation_m = np.asarray(params.base_translation_m, dtype=float)
        axis = np.asarray(params.vibration_tilt_axis) / np.linalg.norm(params.vibration_tilt_axis)
        self._cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                                [-axis[1], axis[0], 0.0]])
        self._direction = (np.asarray(params.vibration_direction)
                           / np.linalg.norm(params.vibration_direction))
        self._omega = 2.0 * np.pi * np.asarray(params.vibration_frequencies_hz)

    def instrument_pose(self, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(R, t)`` of the instrument frame in ``tracker`` at scenario time ``tau_s``
        (:func:`instrument_pose`, evaluated once per instant)."""
        if not self._moving:
            return self._pose
        if self._pose_at is None or self._pose_at[0] != tau_s:
            p = self.params
            wave = np.sin(self._omega * tau_s + np.asarray(p.vibration_phases_rad))
            theta = float(wave @ np.asarray(p.vibration_tilt_amplitudes_rad))
            k = self._cross
            rotation_v = np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)
            shift = float(wave @ np.asarray(p.vibration_amplitudes_m)) * self._direction
            self._pose_at = (tau_s, (rotation_v @ self._rotation_m,
                                     rotation_v @ self._translation_m + shift))
        return self._pose_at[1]

    def instrument_target_m(self, p_tracker_m: np.ndarray, tau_s: float) -> np.ndarray:
        """The point the instrument tracks (optical centre, instrument frame) for an SMR centre.

        Without errors this is ``p_tracker_m`` itself.
        """
        p = p_tracker_m
        if self._geometric:
            p = to_instrument(p, *self.instrument_pose(tau_s))
        if self.sphere_deviation_m != 0.0:
            p = apparent_target_m(p, self.sphere_deviation_m)
        return p

    def ambient_offset_hv(self, illuminance_lx: float, psd: PsdParams) -> tuple[float, float]:
        """Lateral offset ``(d_h, d_v)`` [m] equivalent to the ambient spot shift (spot / (2 ·
        receiver gain))."""
        if not self._ambient:
            return 0.0, 0.0
        shift_x, shift_y = ambient_spot_shift_m(
            illuminance_lx, np.asarray(self.params.ambient_centroid_m), psd).tolist()
        per_offset = 2.0 * psd.receiver_gain
        return shift_x / per_offset, shift_y / per_offset
