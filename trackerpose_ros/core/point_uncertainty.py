"""Standard uncertainty of a compensated point: ranging, angle and air-index noise.

The compensator (``core.compensation``) turns a raw sample into ``p = R s(L, az, el) + t`` with
``L = L_raw · f(T, p, RH) − δ`` and ``s = L (cos el cos az, cos el sin az, sin el)``. To first
order (GUM, JCGM 100:2008 §5.1) the covariance of ``s`` is ``J diag(σ_L², σ_az², σ_el²) Jᵀ``
(``core.spherical.point_covariance``) with the columns of ``J = ∂s/∂(L, az, el)``

- ``∂s/∂L  = (cos el cos az, cos el sin az, sin el)`` (the line of sight ``u``),
- ``∂s/∂az = L cos el (−sin az, cos az, 0)``,
- ``∂s/∂el = L (−sin el cos az, −sin el sin az, cos el)``,

orthogonal: the variance is ``σ_L²`` along the beam, ``(L cos el σ_az)²`` along the azimuth and
``(L σ_el)²`` along the elevation direction; the frame rotation gives ``R Σ Rᵀ``. The distance
variance adds the ranging noise (scaled by ``f``) and the air index:
``σ_L² = (f σ_raw)² + (L_raw σ_f)²``, ``σ_f² = Σ_x (∂f/∂x σ_x)² + Δf²`` over the temperature,
pressure and humidity readings; ``∂f/∂x`` by central differences of the compensator's own index
model (``f = n0 / n``, and ``n`` moves by ≈ −0.93 ppm/K, +0.27 ppm/hPa and −0.0085 ppm/%RH at
20 °C, 1013 hPa, 50 %RH: the closed-form partials of Edlén's equation), and ``Δf`` the known
difference between the applied factor and that of the readings (the weather monitor's
``read_only`` mode, or its update threshold).

*The calibrations' own uncertainty* (GUM type B, from the calibration file): the reflector
offset's ``σ_δ`` adds to the distance, ``σ_L² += σ_δ²``; the elevation offset's to the elevation,
``σ_el² += σ_b²``; the frame's rotation ``σ_r`` and translation ``σ_t`` (:func:`frame_covariance`)
move ``p = R s + t`` by ``δr × R s + δt``. Each is constant over a run, as the distance zero.

Not included: the PSD part of the direction (spot noise over ``2 g L``: ≈ 0.7 µm lateral for
the S1880's 1.4 µm, against ``L σ_az`` = 2.4 µm at 1 m), the notch filters (a 0.25 Hz wide
notch of a 500 Hz band), the illumination calibration's uncertainty and the correlations
between the fitted frame parameters (the calibration files keep only their σ).

*The distance zero* (:class:`DistanceZero`). An IFM measures from the distance it was last set
to: after a beam break an ``ifm_set_by_adm`` tracker sets it to one ADM reading, and homing sets
it in the home nest. Each setting takes that sample's errors along, ``ε_ADM − ε_IFM``
(``core.distance_modes``), as an offset of every later reading until the next setting: its
standard uncertainty ``σ_0`` (``hypot(σ_ADM(L), σ_IFM)`` after the ADM set it, ``σ_IFM`` after
homing, 0 as the emulated tracker starts) adds to the ranging variance, ``σ_L² += (f σ_0)²``.
The compensator cannot see the offset in the points; it follows the settings in the tracker's
distance phases (``/tracker/status``): a phase ``LOST`` or ``ACQUIRING`` of an
``ifm_set_by_adm`` tracker means the ADM sets the next valid distance, ``HOMING`` that homing
does. Both phases precede the first valid sample by at least the acquisition (or homing) time,
so the status that says so arrives before the point it concerns. The offset is constant, not
white: each point's covariance is right, but a filter that fuses many points as independent
still averages it down (``ekf_fusion`` does).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trackerpose_ros.core.distance_modes import (
    DISTANCE_MODES,
    DistanceModeParams,
    DistancePhase,
    adm_sigma_m,
)
from trackerpose_ros.core.environment import EnvironmentSensorParams
from trackerpose_ros.core.params import param, validate
from trackerpose_ros.core.quaternion import skew
from trackerpose_ros.core.tracker_head import TrackerHeadParams

_HEAD = {f.name: f.default for f in dataclasses.fields(TrackerHeadParams)}
_DISTANCE = {f.name: f.default for f in dataclasses.fields(DistanceModeParams)}
_SENSORS = {f.name: f.default for f in dataclasses.fields(EnvironmentSensorParams)}
# Central-difference steps for ∂f/∂(T, p, RH): the truncation error (∝ step²) and the rounding
# error (≈ 1e-16 / step) both stay below 1e-7 of the sensitivities.
SENSITIVITY_STEPS = (0.1, 10.0, 0.01)


def _quadrature(noise: float, resolution: float) -> float:
    """Noise σ combined with the rounding of a reading to ``resolution`` (σ = q / √12)."""
    return math.hypot(noise, resolution / math.sqrt(12.0))


_ENCODER_STEP_RAD = 2.0 * math.pi / 2 ** _HEAD['encoder_resolution_bits']


@dataclass(frozen=True)
class PointUncertaintyParams:
    """What the compensator assumes about the tracker and the weather station (``uncertainty.``).

    The defaults are the emulated devices' defaults (``TrackerHeadParams``,
    ``DistanceModeParams``, ``EnvironmentSensorParams``, where they are cited): noise combined
    with the reading resolution. Set them with the devices' values when those change.
    """

    distance_mode: str = param(_DISTANCE['mode'], "the tracker's distance mode (adm: ADM noise; "
                               'ifm, ifm_set_by_adm: IFM noise)', choices=DISTANCE_MODES)
    # σ 1.2 µm (API T3, Hughes et al. 2011) ⊕ the λ/4 reading resolution.
    ifm_sigma_m: float = param(_quadrature(_HEAD['distance_noise_m'], _HEAD['ifm_resolution_m']),
                               'IFM distance standard uncertainty', 'm', low=0.0, high=1e-3)
    # Leica AT500 manual / ISO 10360-10: ±(10 µm + 0.3 µm/m) MPE, σ half of it.
    adm_accuracy_constant_m: float = param(_DISTANCE['adm_accuracy_constant_m'],
                                           'ADM accuracy (MPE), constant part a', 'm',
                                           low=0.0, high=1e-2)
    adm_accuracy_per_m: float = param(_DISTANCE['adm_accuracy_per_m'], 'ADM accuracy (MPE), '
                                      'part b proportional to the distance', 'm/m',
                                      low=0.0, high=1e-3)
    # σ_az 0.49″, σ_el 0.69″ (API T3, Hughes et al. 2011) ⊕ one count of a 24-bit encoder.
    azimuth_sigma_rad: float = param(_quadrature(_HEAD['encoder_noise_azimuth_rad'],
                                                 _ENCODER_STEP_RAD),
                                     'azimuth standard uncertainty', 'rad', low=0.0, high=1e-2)
    elevation_sigma_rad: float = param(_quadrature(_HEAD['encoder_noise_elevation_rad'],
                                                   _ENCODER_STEP_RAD),
                                       'elevation standard uncertainty', 'rad', low=0.0,
                                       high=1e-2)
    # Pt100 class A noise 0.01 °C, PTB330 3 Pa, PTU300 0.1 %RH (environment.py) ⊕ resolution;
    # a sensor's calibration offset belongs here too when it is known (GUM type B).
    temperature_sigma_c: float = param(
        _quadrature(_SENSORS['temperature_noise_c'], _SENSORS['temperature_resolution_c']),
        'air temperature standard uncertainty', 'degC', low=0.0, high=10.0)
    pressure_sigma_pa: float = param(
        _quadrature(_SENSORS['pressure_noise_pa'], _SENSORS['pressure_resolution_pa']),
        'air pressure standard uncertainty', 'Pa', low=0.0, high=1e4)
    humidity_sigma: float = param(
        _quadrature(_SENSORS['relative_humidity_noise'], _SENSORS['relative_humidity_resolution']),
        'relative humidity standard uncertainty (fraction)', '', low=0.0, high=1.0)
    # A quantity with no reading (none received yet, or weather_monitor not read_and_update)
    # is the compensator's manual value: a workshop's nominal air, not measured. 3 K covers a
    # 15–25 °C hall at 2σ (ISO 1 reference 20 °C), 1 kPa the weather's ±2 kPa at a site whose
    # mean is entered, 0.2 a 10–90 % humidity range.
    manual_temperature_sigma_c: float = param(
        3.0, 'temperature standard uncertainty of the manual value (no reading)', 'degC',
        low=0.0, high=50.0)
    manual_pressure_sigma_pa: float = param(
        1000.0, 'pressure standard uncertainty of the manual value (no reading)', 'Pa',
        low=0.0, high=5e4)
    manual_humidity_sigma: float = param(
        0.2, 'relative humidity standard uncertainty of the manual value (no reading)', '',
        low=0.0, high=1.0)

    def __post_init__(self) -> None:
        validate(self)


def ranging_sigma_m(params: PointUncertaintyParams, distance_m: float) -> float:
    """Standard uncertainty [m] of the raw distance: the IFM's, or the ADM's at ``distance_m``."""
    if params.distance_mode == 'adm':
        # adm_sigma_m reads the two accuracy fields, named here as in DistanceModeParams.
        return adm_sigma_m(params, distance_m)
    return params.ifm_sigma_m


def factor_gradient(factor: Callable[[float, float, float], float],
                    conditions: tuple[float, float, float],
                    steps: tuple[float, float, float] = SENSITIVITY_STEPS) -> np.ndarray:
    """``∂f/∂(T, p, RH)`` (3,) of a distance factor ``f(T [°C], p [Pa], RH)`` by central
    differences at ``conditions``."""
    gradient = np.empty(3)
    for i, step in enumerate(steps):
        up, down = list(conditions), list(conditions)
        up[i] += step
        down[i] -= step
        gradient[i] = (factor(*up) - factor(*down)) / (2.0 * step)
    return gradient


def factor_sigma(params: PointUncertaintyParams, gradient: np.ndarray,
                 deviation: float = 0.0, manual: tuple[bool, ...] = (False,) * 3) -> float:
    """Standard uncertainty of the distance factor: the readings' uncertainties through
    ``gradient`` (:func:`factor_gradient`), plus a known ``deviation`` of the applied factor.
    ``manual`` says which of temperature, pressure and humidity are the manual values (their
    ``manual_*_sigma`` apply instead)."""
    read = (params.temperature_sigma_c, params.pressure_sigma_pa, params.humidity_sigma)
    unread = (params.manual_temperature_sigma_c, params.manual_pressure_sigma_pa,
              params.manual_humidity_sigma)
    sigmas = np.array([u if m else r for r, u, m in zip(read, unread, manual, strict=True)])
    return float(math.sqrt(float(np.sum((np.asarray(gradient) * sigmas) ** 2)) + deviation ** 2))


def distance_sigma_m(params: PointUncertaintyParams, raw_distance_m: float, factor: float,
                     sigma_factor: float, zero_sigma_m: float = 0.0) -> float:
    """Standard uncertainty [m] of the compensated distance ``L_raw · f``, the raw distance
    measured from a zero of standard uncertainty ``zero_sigma_m`` (:class:`DistanceZero`); the
    reflector offset's is the calibration's (``core.compensation.CalibrationUncertainty``)."""
    return math.hypot(factor * ranging_sigma_m(params, raw_distance_m),
                      factor * zero_sigma_m, raw_distance_m * sigma_factor)


def frame_covariance(rotated_point_m: np.ndarray, rotation_sigma_rad: np.ndarray,
                     translation_sigma_m: np.ndarray) -> np.ndarray:
    """Covariance (3, 3) [m²] the uncertainty of a calibrated frame adds to ``p = R s + t``
    (first order): a small rotation error ``δr`` (in ``tracker``) moves it by ``δr × R s``, a
    translation error by ``δt``: ``[Rs]× diag(σ_r²) [Rs]×ᵀ + diag(σ_t²)``, ``rotated_point_m``
    being ``R s``."""
    cross = skew(np.asarray(rotated_point_m, dtype=float))
    return cross @ np.diag(np.square(rotation_sigma_rad)) @ cross.T \
        + np.diag(np.square(translation_sigma_m))


class DistanceZero:
    """How the tracker's IFM was last set, followed through its distance phases (module
    docstring, "The distance zero").

    Parameters
    ----------
    params : PointUncertaintyParams
        The distance mode, the ADM accuracy and the IFM's σ (replaceable: ``self.params``).
    """

    def __init__(self, params: PointUncertaintyParams) -> None:
        self.params = params
        self.set_by = 'start'  # 'start' (the emulated tracker starts exactly homed), 'home', 'adm'

    def observe(self, phase: DistancePhase) -> None:
        """Take the distance phase of one tracker sample (samples in time order)."""
        if phase == DistancePhase.HOMING:
            self.set_by = 'home'
        elif phase in (DistancePhase.LOST, DistancePhase.ACQUIRING) \
                and self.params.distance_mode == 'ifm_set_by_adm':
            self.set_by = 'adm'

    @property
    def exact(self) -> bool:
        """The zero is known exactly (σ 0 at every distance): an ``adm`` tracker (every reading
        absolute, its noise the ranging σ) or the emulated tracker as it starts."""
        return self.params.distance_mode == 'adm' or self.set_by == 'start'

    def sigma_m(self, distance_m: float) -> float:
        """Standard uncertainty [m] of the zero the distance at ``distance_m`` is read from."""
        if self.exact:
            return 0.0
        if self.set_by == 'home':
            return self.params.ifm_sigma_m
        return math.hypot(adm_sigma_m(self.params, distance_m), self.params.ifm_sigma_m)
