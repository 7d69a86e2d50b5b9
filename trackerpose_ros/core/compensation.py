"""The environment compensator: raw spherical sample → compensated SMR centre in ``tracker``.

Per sample (CONTRACT.md "Refractive index" and "/tracker/point"), in this order:

1. distance ``L = L_raw · n₀ / n(T, p, RH)`` with the latest air readings — Ciddor (1996) by
   default, Edlén selectable, the group index for an ADM, or the paper's regression
   ``L = L_raw / (1 + b(T, p, RH))`` (``regression_index``); then, with a calibration:
2. ``L −= δ`` (reflector optical-centre offset, :class:`SphereCalibration`);
3. ``el −= b_el`` (elevation encoder offset, :class:`CoordinateCalibration`);
4. the point in the instrument frame ``s(L, az, el)`` minus the ambient-light bias of the
   direction, ``b_h h + b_v v`` interpolated at the illuminance (:class:`IlluminationCalibration`);
5. ``p = R s + t`` (instrument frame in ``tracker``, :class:`CoordinateCalibration`);
6. notch filters at the identified vibration frequencies (:class:`VibrationCalibration`).

With no calibration only step 1 applies, and the direction is left as measured. The index is
recomputed only when a reading changes (10 Hz), never per sample. Missing readings are replaced
by the manual air values (by default the nominal conditions) and stale ones kept; both are
reported by :meth:`environment_state`. Implausible readings raise ``ValueError`` and leave the
last valid value in place.

The weather monitor (``weather_monitor``, as Leica trackers name the settings): ``not_connected``
uses the manual T/p/RH and ignores the air readings; ``read_only`` takes and reports them but
keeps the index of the manual values; ``read_and_update`` (default) applies the index of the
readings whenever it moves by more than ``refraction_update_threshold_ppm`` from the applied one
(default 0: every change). :meth:`covariance` gives each point's uncertainty
(``core.point_uncertainty``).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from trackerpose_ros.core.notch import NotchFilter, notch_sos
from trackerpose_ros.core.params import param, validate
from trackerpose_ros.core.point_uncertainty import (
    DistanceZero,
    PointUncertaintyParams,
    distance_sigma_m,
    factor_gradient,
    factor_sigma,
    frame_covariance,
)
from trackerpose_ros.core.quaternion import matrix_from_rotvec
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_GROUP_INDEX,
    NOMINAL_REFRACTIVE_INDEX,
    VALID_PRESSURE_PA,
    VALID_RELATIVE_HUMIDITY,
    VALID_TEMPERATURE_C,
    ciddor_group_index,
    ciddor_index,
    edlen_index,
)
from trackerpose_ros.core.regression_index import relative_bias, term_count
from trackerpose_ros.core.spherical import beam_basis, point_covariance, spherical_to_cartesian

# CONTRACT.md: n0 is Ciddor at 20 °C, 101 325 Pa, 50 % RH; used until the first readings arrive.
NOMINAL_CONDITIONS = {'temperature': 20.0, 'pressure': 101325.0, 'humidity': 0.5,
                      'illuminance': 0.0}
# Plausible readings: the stated range of the index equations (NIST EMT §VI) and, for light,
# 0 lx to direct sunlight (≈1e5 lx) with margin.
PLAUSIBLE = {'temperature': VALID_TEMPERATURE_C, 'pressure': VALID_PRESSURE_PA,
             'humidity': VALID_RELATIVE_HUMIDITY, 'illuminance': (0.0, 2e5)}
UNITS = {'temperature': 'degC', 'pressure': 'Pa', 'humidity': '(fraction)', 'illuminance': 'lx'}
AIR = ('temperature', 'pressure', 'humidity')
WEATHER_MONITOR_MODES = ('not_connected', 'read_only', 'read_and_update')
# Samples passed unfiltered after a gap while the notch filter's start state (position and
# velocity, a line fitted to them) is estimated. The vibration, unknown to that state, then
# decays from its full amplitude as (t/τ) exp(−t/τ), τ = Q / (π f0): 1.3 s at 5 Hz, Q = 20.
NOTCH_START_SAMPLES = 20
# The uncertainties of the emulated devices' defaults (core.point_uncertainty).
DEFAULT_UNCERTAINTY = PointUncertaintyParams()


@dataclass(frozen=True)
class CompensatorParams:
    """Parameters of the ``environment_compensator`` node (ROS names, CONTRACT.md)."""

    nominal_refractive_index: float = param(
        NOMINAL_REFRACTIVE_INDEX, 'index n0 the raw distance was computed with', '',
        low=1.0, high=1.001)
    nominal_group_index: float = param(
        NOMINAL_GROUP_INDEX, 'group index n0_g the raw distance was computed with (index_kind '
        'group: an ADM)', '', low=1.0, high=1.001)
    index_model: str = param('ciddor', 'air index: ciddor (1996), edlen (Birch & Downs) or the '
                             'regression of the calibration file',
                             choices=('ciddor', 'edlen', 'regression'), read_only=True)
    index_kind: str = param('phase', 'phase index (interferometer) or group index (ADM, Ciddor '
                            'only)', choices=('phase', 'group'), read_only=True)
    wavelength_vac_m: float = param(HENE_VACUUM_WAVELENGTH_M, 'vacuum wavelength of the '
                                    'ranging laser', 'm', low=300e-9, high=1700e-9,
                                    read_only=True)
    # No CO2 sensor on the rig: Ciddor's standard 450 µmol/mol (NIST calculator default).
    co2_ppm: float = param(450.0, 'CO2 mole fraction assumed', 'umol/mol', low=0.0, high=2000.0)
    calibration_file: str = param('', "calibration YAML written by 'trackerpose calibrate' "
                                  "(empty: the refractive index is the only correction)",
                                  read_only=True)
    # Ten periods of the 10 Hz environment sensors.
    environment_timeout_s: float = param(1.0, 'rig time without a new reading after which that '
                                         'reading counts as stale', 's', low=0.01, high=3600.0)
    # The weather-monitor settings of Leica's tracker interface (emScon ES_WeatherMonitorStatus:
    # NotConnected, ReadOnly, ReadAndCalculateRefractions).
    weather_monitor: str = param('read_and_update', 'not_connected: the manual air values, '
                                 '/env air readings ignored; read_only: readings reported, the '
                                 'index from the manual values; read_and_update: the index from '
                                 'the readings', choices=WEATHER_MONITOR_MODES)
    # 0: every changed reading updates the index (the emulator's reference). Trackers hold it
    # for small changes: PC-DMIS Portable updates a Leica tracker's index for changes above
    # 5 ppm; the AT401 firmware only when the 6th decimal changes, ≤ 0.5 ppm (Dvořáček 2013).
    refraction_update_threshold_ppm: float = param(
        0.0, 'read_and_update: apply a new index only when it differs from the applied one by '
        'more than this', 'ppm', low=0.0, high=1000.0)
    # 0: a reading counts from its arrival (the readings are slow: 10 Hz). In lockstep the
    # orchestrator sets one environment period (plus the link delay), so which reading a point
    # gets depends on stamps only, not on whether the reading or the point arrived first.
    reading_lag_s: float = param(0.0, 'use for a point only the readings stamped at least this '
                                 'long before it (0: each reading from its arrival)', 's',
                                 low=0.0, high=3600.0)
    # Defaults: the nominal conditions n0 refers to (CONTRACT.md).
    manual_temperature_c: float = param(20.0, 'air temperature entered by hand (used when not '
                                        'read, or no reading yet)', 'degC',
                                        low=VALID_TEMPERATURE_C[0], high=VALID_TEMPERATURE_C[1])
    manual_pressure_pa: float = param(101325.0, 'air pressure entered by hand', 'Pa',
                                      low=VALID_PRESSURE_PA[0], high=VALID_PRESSURE_PA[1])
    manual_humidity: float = param(0.5, 'relative humidity entered by hand (fraction)', '',
                                   low=VALID_RELATIVE_HUMIDITY[0],
                                   high=VALID_RELATIVE_HUMIDITY[1])

    def __post_init__(self) -> None:
        validate(self)
        if self.index_kind == 'group' and self.index_model != 'ciddor':
            raise ValueError(f'index_kind = group needs index_model = ciddor, got '
                             f'{self.index_model!r}')


def _equal_lengths(instance: object, names: tuple[str, ...], minimum: int = 0) -> None:
    lengths = {n: len(getattr(instance, n)) for n in names}
    if len(set(lengths.values())) != 1 or min(lengths.values()) < minimum:
        raise ValueError(f'{", ".join(names)} must have equal lengths of at least {minimum}, '
                         f'got {lengths}')


@dataclass(frozen=True)
class IndexRegressionCalibration:
    """The paper's regression of the relative distance bias over (T, p, RH)."""

    degree: int = param(2, 'polynomial degree (1: 3 terms, 2: 9 terms)', low=1, high=2)
    reference: tuple = param((20.0, 101325.0, 0.5), 'nominal conditions T0 [degC], p0 [Pa], RH0',
                             length=3)
    coefficients: tuple = param((), 'coefficients of the bias polynomial', element=float)
    coefficient_sigma: tuple = param((), 'standard uncertainties of the coefficients',
                                     element=float)
    residual_rms: float = param(0.0, 'relative residual RMS of the fit', '', low=0.0, high=1.0)
    # The air the fit saw (min, max; empty: not recorded, e.g. a file written before): a
    # polynomial is only known there (degree 2 beyond it: 0.76 µm off Ciddor at 35 °C, 10 m).
    temperature_range_c: tuple = param((), 'temperature range of the fit (min, max)', 'degC',
                                       element=float)
    pressure_range_pa: tuple = param((), 'pressure range of the fit (min, max)', 'Pa',
                                     element=float)
    humidity_range: tuple = param((), 'relative-humidity range of the fit (min, max)', '',
                                  element=float)

    def __post_init__(self) -> None:
        validate(self)
        for name in ('temperature_range_c', 'pressure_range_pa', 'humidity_range'):
            bounds = getattr(self, name)
            if bounds and (len(bounds) != 2 or not bounds[0] <= bounds[1]):
                raise ValueError(f'{name} must be empty or (min, max), got {list(bounds)}')
        if len(self.coefficients) != term_count(self.degree):
            raise ValueError(f'coefficients must have {term_count(self.degree)} values for '
                             f'degree {self.degree}, got {len(self.coefficients)}')


@dataclass(frozen=True)
class SphereCalibration:
    """Offset of the reflector's optical centre along the beam (mean against a reference)."""

    offset_m: float = param(0.0, 'reflector offset subtracted from the distance', 'm',
                            low=-1e-3, high=1e-3)
    uncertainty_m: float = param(0.0, 'standard uncertainty of offset_m', 'm', low=0.0,
                                 high=1e-3)
    placements: int = param(0, 'placements averaged', low=0, high=1000000)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class CoordinateCalibration:
    """Elevation encoder offset and instrument frame in ``tracker`` (``registration``)."""

    elevation_bias_rad: float = param(0.0, 'elevation encoder offset b_el', 'rad',
                                      low=-0.01, high=0.01)
    rotation_vector_rad: tuple = param((0.0, 0.0, 0.0), 'rotation vector of the instrument '
                                       'frame in tracker (includes the azimuth offset)', 'rad',
                                       low=-0.1, high=0.1, length=3)
    translation_m: tuple = param((0.0, 0.0, 0.0), 'instrument origin in tracker', 'm',
                                 low=-0.1, high=0.1, length=3)
    sigma: tuple = param((0.0,) * 7, 'standard uncertainties of b_el, rotation (3), '
                         'translation (3)', length=7, low=0.0)
    residual_rms_m: float = param(0.0, 'RMS point residual of the fit', 'm', low=0.0, high=1.0)
    points: int = param(0, 'reference points used', low=0, high=100000)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class IlluminationCalibration:
    """Direction bias against illuminance (lateral offset at the SMR along ``h`` and ``v``)."""

    illuminance_lx: tuple = param((), 'illuminance of each map point (increasing)', 'lx',
                                  low=0.0, high=2e5, element=float)
    bias_h_m: tuple = param((), 'lateral bias along increasing azimuth at each point', 'm',
                            element=float)
    bias_v_m: tuple = param((), 'lateral bias along increasing elevation at each point', 'm',
                            element=float)

    def __post_init__(self) -> None:
        validate(self)
        _equal_lengths(self, ('illuminance_lx', 'bias_h_m', 'bias_v_m'), minimum=1)
        if np.any(np.diff(self.illuminance_lx) <= 0.0):
            raise ValueError(f'illuminance_lx [lx] must increase, got {list(self.illuminance_lx)}')


@dataclass(frozen=True)
class VibrationCalibration:
    """Identified vibration frequencies and the notch filters that suppress them."""

    frequencies_hz: tuple = param((), 'identified vibration frequencies', 'Hz', low=0.01,
                                  high=1e4, element=float)
    frequency_sigma_hz: tuple = param((), 'standard uncertainty of each frequency', 'Hz',
                                      low=0.0, element=float)
    amplitudes_m: tuple = param((), 'amplitude of each component (largest axis)', 'm', low=0.0,
                                element=float)
    # Measured on 20 s of the default trajectory with 10 µm at 5 Hz and 4 µm at 12 Hz, the first
    # 3 s left out: the residual of the group-delay-free notch is 3.1 µm RMS at Q = 10, 0.9 µm at
    # Q = 20 and 1.7 µm at Q = 40 (it settles more slowly).
    q_factor: float = param(20.0, 'quality factor of each notch (f0 / bandwidth)', '',
                            low=0.5, high=1000.0)

    def __post_init__(self) -> None:
        validate(self)
        _equal_lengths(self, ('frequencies_hz', 'frequency_sigma_hz', 'amplitudes_m'))


@dataclass(frozen=True)
class Calibration:
    """The sections of a calibration file; ``None`` = not calibrated."""

    index: IndexRegressionCalibration | None = None
    sphere: SphereCalibration | None = None
    coordinates: CoordinateCalibration | None = None
    illumination: IlluminationCalibration | None = None
    vibration: VibrationCalibration | None = None


class CalibrationUncertainty:
    """The covariance the calibrations' own uncertainty gives a compensated point
    (``core.point_uncertainty``, "The calibrations' own uncertainty"): the reflector offset's
    ``σ_δ²`` along the beam, the elevation offset's ``(L σ_b)²`` along increasing elevation (both
    in the instrument frame, then rotated into ``tracker``), and the frame's rotation and
    translation (:func:`frame_covariance`). Constant over a run, so a filter fusing the points
    inherits it in full (``sim.fusion_stage``); :meth:`EnvironmentCompensator.covariance` adds it
    to every point's.

    Parameters
    ----------
    calibration : Calibration
        Its ``sphere`` and ``coordinates`` sections are read (the frame is set up once).
    """

    def __init__(self, calibration: Calibration) -> None:
        self.sphere_sigma_m = calibration.sphere.uncertainty_m if calibration.sphere else 0.0
        frame = calibration.coordinates
        self.frame = frame
        self.rotation = matrix_from_rotvec(frame.rotation_vector_rad) if frame else np.eye(3)
        self.translation_m = np.asarray(frame.translation_m) if frame else np.zeros(3)

    @property
    def active(self) -> bool:
        """Whether any of its uncertainties is non-zero (else :meth:`covariance` is zero)."""
        return self.sphere_sigma_m > 0.0 or (self.frame is not None and any(self.frame.sigma))

    def covariance(self, point_m: np.ndarray) -> np.ndarray:
        """Covariance (3, 3) [m²] in ``tracker`` at the compensated point ``point_m``."""
        rotated = np.asarray(point_m, dtype=float) - self.translation_m  # R s
        length = float(np.linalg.norm(rotated))
        covariance = np.zeros((3, 3))
        if length == 0.0 or not math.isfinite(length):
            return covariance
        s = self.rotation.T @ rotated
        beam, _, up = beam_basis(math.atan2(s[1], s[0]),
                                 math.asin(max(-1.0, min(1.0, s[2] / length))))
        covariance += self.sphere_sigma_m ** 2 * np.outer(beam, beam)
        if self.frame is not None:
            sigma = self.frame.sigma
            covariance += (length * sigma[0]) ** 2 * np.outer(up, up)
            covariance = self.rotation @ covariance @ self.rotation.T \
                + frame_covariance(rotated, sigma[1:4], sigma[4:7])
        return covariance


# The sections of a calibration file, by name.
SECTION_TYPES: dict[str, type] = {'index': IndexRegressionCalibration, 'sphere': SphereCalibration,
                 'coordinates': CoordinateCalibration, 'illumination': IlluminationCalibration,
                 'vibration': VibrationCalibration}


def check_reading(quantity: str, value: float) -> float:
    """``value`` as a float, or ``ValueError`` if it is not finite or not plausible."""
    low, high = PLAUSIBLE[quantity]
    value = float(value)
    if not math.isfinite(value) or not low <= value <= high:
        raise ValueError(f'{quantity} {value!r} {UNITS[quantity]} is outside the plausible range '
                         f'[{low:g}, {high:g}]')
    return value


def index_factor(params: CompensatorParams, calibration: Calibration, temperature_c: float,
                 pressure_pa: float, relative_humidity: float) -> tuple[float, float]:
    """``(L / L_raw, n)``: the distance factor and the air index it used (NaN for regression)."""
    if params.index_model == 'regression':
        reg = calibration.index
        bias = relative_bias(reg.coefficients, reg.degree, reg.reference, temperature_c,
                             pressure_pa, relative_humidity)[0]
        return 1.0 / (1.0 + float(bias)), math.nan
    wavelength = params.wavelength_vac_m
    if params.index_model == 'edlen':
        n = edlen_index(wavelength, temperature_c, pressure_pa, relative_humidity)
    elif params.index_kind == 'group':
        n = ciddor_group_index(wavelength, temperature_c, pressure_pa, relative_humidity,
                               params.co2_ppm)
        return params.nominal_group_index / float(n), float(n)
    else:
        n = ciddor_index(wavelength, temperature_c, pressure_pa, relative_humidity,
                         params.co2_ppm)
    return params.nominal_refractive_index / float(n), float(n)


def check_calibration(params: CompensatorParams, calibration: Calibration) -> None:
    """``ValueError`` if ``params`` need a part of the calibration it lacks (the regression
    index model needs the index section)."""
    if params.index_model == 'regression' and calibration.index is None:
        raise ValueError('index_model = regression needs a calibration file with an index '
                         'section (trackerpose calibrate index)')


class EnvironmentCompensator:
    """Holds the latest readings, the cached distance factor and the notch-filter state.

    Parameters
    ----------
    params : CompensatorParams
        Index model and nominal index (replaceable: ``self.params = ...``).
    calibration : Calibration
        The calibrated corrections (default: none).
    sample_rate_hz : float
        The tracker's sample rate (the trigger rate): the notch filters are designed for it and a
        stamp gap of more than 1.5 periods restarts them.
    uncertainty : PointUncertaintyParams
        The tracker's and the weather station's uncertainties, for :meth:`covariance`
        (replaceable: ``self.uncertainty = ...``).
    """

    def __init__(self, params: CompensatorParams, calibration: Calibration = Calibration(),
                 sample_rate_hz: float = 1000.0,
                 uncertainty: PointUncertaintyParams = DEFAULT_UNCERTAINTY) -> None:
        check_calibration(params, calibration)
        self.calibration = calibration
        self.sample_rate_hz = float(sample_rate_hz)
        self.readings = dict(NOMINAL_CONDITIONS)
        self.reading_stamps_s: dict[str, float | None] = dict.fromkeys(NOMINAL_CONDITIONS)
        self._queued: list[tuple[float, str, float]] = []  # (stamp, quantity, value), by stamp
        self._params = params
        self._uncertainty = uncertainty
        self.zero = DistanceZero(uncertainty)
        self._dirty = True
        self._settings_changed = True
        # (air (T, p, RH), factor, index): applied, of the readings (None when not read), and of
        # the manual values.
        self._applied: tuple[tuple[float, ...], float, float] = ((), 1.0, math.nan)
        self._read: tuple[tuple[float, ...], float, float] | None = None
        self._manual: tuple[tuple[float, ...], float, float] = ((), 1.0, math.nan)
        self._sigma_factor: float | None = None  # cached with the applied factor
        self._bias_hv = (0.0, 0.0)
        c = calibration
        self._offset_m = c.sphere.offset_m if c.sphere else 0.0
        self._elevation_bias_rad = c.coordinates.elevation_bias_rad if c.coordinates else 0.0
        self._rotation = (matrix_from_rotvec(c.coordinates.rotation_vector_rad)
                          if c.coordinates else None)
        self._translation = np.asarray(c.coordinates.translation_m) if c.coordinates else None
        self.calibration_uncertainty = CalibrationUncertainty(c)
        self._notch = None
        if c.vibration is not None and c.vibration.frequencies_hz:
            self._notch = NotchFilter(notch_sos(c.vibration.frequencies_hz, c.vibration.q_factor,
                                                self.sample_rate_hz))
        self._last_stamp_s: float | None = None
        self._start: list[np.ndarray] = []
        self.notch_restarts = 0
        self._apply_settings()

    @property
    def params(self) -> CompensatorParams:
        return self._params

    @params.setter
    def params(self, params: CompensatorParams) -> None:
        self._params = params
        self._dirty = True
        self._settings_changed = True
        self._apply_settings()

    def _apply_settings(self) -> None:
        """With an update threshold the applied index depends on when readings come: apply the
        present ones now (without one, the lazy refresh gives the same index)."""
        if self._params.refraction_update_threshold_ppm > 0.0:
            self._refresh()

    @property
    def uncertainty(self) -> PointUncertaintyParams:
        return self._uncertainty

    @uncertainty.setter
    def uncertainty(self, uncertainty: PointUncertaintyParams) -> None:
        self._uncertainty = uncertainty
        self.zero.params = uncertainty
        self._sigma_factor = None

    @property
    def required(self) -> tuple[str, ...]:
        """The readings this compensation uses (the air ones unless the weather monitor is
        ``not_connected``)."""
        air = () if self._params.weather_monitor == 'not_connected' else AIR
        return air + (('illuminance',) if self.calibration.illumination else ())

    def set_reading(self, quantity: str, stamp_s: float, value: float) -> bool:
        """Take a reading (``temperature`` [°C], ``pressure`` [Pa], ``humidity`` [0…1],
        ``illuminance`` [lx]); ``ValueError`` if implausible (the last valid value stays).

        Returns False for an air reading ignored because the weather monitor is
        ``not_connected``, else True.
        """
        if quantity in AIR and self._params.weather_monitor == 'not_connected':
            return False
        value = check_reading(quantity, value)
        if self._params.reading_lag_s > 0.0:
            bisect.insort(self._queued, (float(stamp_s), quantity, value))
            return True
        self._apply_reading(quantity, float(stamp_s), value)
        return True

    def _release_readings(self, stamp_s: float) -> None:
        """Apply the queued readings stamped ``reading_lag_s`` or more before ``stamp_s``, in
        stamp order."""
        cutoff = stamp_s - self._params.reading_lag_s + 1e-9
        while self._queued and self._queued[0][0] <= cutoff:
            taken_s, quantity, value = self._queued.pop(0)
            self._apply_reading(quantity, taken_s, value)

    def _apply_reading(self, quantity: str, stamp_s: float, value: float) -> None:
        # A first reading changes the air even if it equals the manual value: it is measured now.
        if value != self.readings[quantity] or self.reading_stamps_s[quantity] is None:
            self.readings[quantity] = value
            self._dirty = True
        self.reading_stamps_s[quantity] = stamp_s

    def environment_state(self, stamp_s: float) -> dict[str, str]:
        """The required readings that are ``'missing'`` (manual value used), ``'stale'`` (last
        value kept) or, with the regression model, ``'extrapolated'`` (outside the air its fit
        saw) at rig time ``stamp_s``; empty when all are fresh."""
        state = {}
        for quantity in self.required:
            taken = self.reading_stamps_s[quantity]
            if taken is None:
                state[quantity] = 'missing'
            elif stamp_s - taken > self._params.environment_timeout_s:
                state[quantity] = 'stale'
            elif self._outside_fit(quantity):
                state[quantity] = 'extrapolated'
        return state

    def _outside_fit(self, quantity: str) -> bool:
        """Whether the regression is applied to a reading of ``quantity`` outside its fit."""
        if self._params.index_model != 'regression' or quantity not in AIR:
            return False
        index = self.calibration.index
        bounds = {'temperature': index.temperature_range_c, 'pressure': index.pressure_range_pa,
                  'humidity': index.humidity_range}[quantity]
        return bool(bounds) and not bounds[0] <= self.readings[quantity] <= bounds[1]

    @property
    def factor(self) -> float:
        """The applied ``L / L_raw`` (``n0 / n``, or the regression's)."""
        if self._dirty:
            self._refresh()
        return self._applied[1]

    @property
    def index(self) -> float:
        """The applied air index (NaN with the regression model)."""
        if self._dirty:
            self._refresh()
        return self._applied[2]

    @property
    def unapplied_ppm(self) -> float | None:
        """With ``read_only``, the readings' index against the applied manual one [ppm]
        (``None`` with another weather monitor)."""
        if self._params.weather_monitor != 'read_only':
            return None
        return (self.reading_index / self.index - 1.0) * 1e6

    @property
    def reading_index(self) -> float:
        """The air index of the readings (NaN with the regression model or ``not_connected``)."""
        if self._dirty:
            self._refresh()
        return math.nan if self._read is None else self._read[2]

    def _refresh(self) -> None:
        """Recompute the index of the readings and, by the weather-monitor mode, the applied one:
        the manual values' (``not_connected``, ``read_only``), or the readings' when they moved
        it by more than ``refraction_update_threshold_ppm`` or the settings changed."""
        p = self._params
        manual = (p.manual_temperature_c, p.manual_pressure_pa, p.manual_humidity)
        if p.weather_monitor != 'read_and_update' and self._settings_changed:
            self._manual = (manual, *index_factor(p, self.calibration, *manual))
        self._read = None
        if p.weather_monitor != 'not_connected':
            # A reading not taken yet is replaced by the manual value.
            air = tuple(self.readings[q] if self.reading_stamps_s[q] is not None else m
                        for q, m in zip(AIR, manual, strict=True))
            self._read = (air, *index_factor(p, self.calibration, *air))
        if p.weather_monitor != 'read_and_update':
            self._applied = self._manual
        elif self._settings_changed or (abs(self._read[1] / self._applied[1] - 1.0) * 1e6
                                        > p.refraction_update_threshold_ppm):
            self._applied = self._read
        self._settings_changed = False
        self._sigma_factor = None
        r = self.readings
        illumination = self.calibration.illumination
        if illumination is not None:
            self._bias_hv = (float(np.interp(r['illuminance'], illumination.illuminance_lx,
                                             illumination.bias_h_m)),
                             float(np.interp(r['illuminance'], illumination.illuminance_lx,
                                             illumination.bias_v_m)))
        self._dirty = False

    def distance_m(self, raw_distance_m: float) -> float:
        """Steps 1–2: the corrected distance of a raw reading."""
        if self._dirty:
            self._refresh()
        return raw_distance_m * self._applied[1] - self._offset_m

    def covariance(self, distance_m: float, azimuth_rad: float,
                   elevation_rad: float) -> np.ndarray:
        """Covariance (3, 3) [m²] in ``tracker`` of the point :meth:`compensate` gives for this
        raw sample: ranging, angle and index uncertainties and the distance zero's (``self.zero``
        follows the tracker's distance phases; ``core.point_uncertainty``)."""
        if self._dirty:
            self._refresh()
        air, factor, _ = self._applied
        u = self._uncertainty
        if self._sigma_factor is None:
            gradient = factor_gradient(
                lambda t, p, h: index_factor(self._params, self.calibration, t, p, h)[0], air)
            deviation = 0.0 if self._read is None else self._read[1] - factor
            self._sigma_factor = factor_sigma(u, gradient, deviation, self._manual_air())
        length = self.distance_m(distance_m)
        elevation = elevation_rad - self._elevation_bias_rad
        covariance = point_covariance(length, azimuth_rad, elevation,
                                      distance_sigma_m(u, distance_m, factor, self._sigma_factor,
                                                       self.zero.sigma_m(distance_m)),
                                      u.azimuth_sigma_rad, u.elevation_sigma_rad)
        if self._rotation is not None:
            covariance = self._rotation @ covariance @ self._rotation.T
        if self.calibration_uncertainty.active:
            s = spherical_to_cartesian(length, azimuth_rad, elevation)
            point = s if self._rotation is None else self._rotation @ s + self._translation
            covariance = covariance + self.calibration_uncertainty.covariance(point)
        return covariance

    def _manual_air(self) -> tuple[bool, ...]:
        """Which of temperature, pressure and humidity are known only as the manual values: all
        with ``not_connected``, else those without a reading yet (``read_only`` applies the
        manual values but knows the readings: their difference is the factor's deviation)."""
        unread = self._params.weather_monitor == 'not_connected'
        return tuple(unread or self.reading_stamps_s[q] is None for q in AIR)

    def compensate(self, stamp_s: float, distance_m: float, azimuth_rad: float,
                   elevation_rad: float) -> np.ndarray:
        """The compensated SMR centre (3,) in ``tracker`` of one raw sample stamped ``stamp_s``."""
        if self._queued:
            self._release_readings(stamp_s)
        length = self.distance_m(distance_m)
        el = elevation_rad - self._elevation_bias_rad
        ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
        ce, se = math.cos(el), math.sin(el)
        x, y, z = length * ce * ca, length * ce * sa, length * se
        if self.calibration.illumination is not None:
            bh, bv = self._bias_hv
            x, y, z = x + bh * sa + bv * se * ca, y - bh * ca + bv * se * sa, z - bv * ce
        point = np.array([x, y, z])
        if self._rotation is not None:
            point = self._rotation @ point + self._translation
        if self._notch is not None:
            point = self._filter(stamp_s, point)
        return point

    def _filter(self, stamp_s: float, point: np.ndarray) -> np.ndarray:
        period = 1.0 / self.sample_rate_hz
        last, self._last_stamp_s = self._last_stamp_s, stamp_s
        if last is None or not 0.5 * period < stamp_s - last < 1.5 * period:
            self._start = []
            self.notch_restarts += 1
        if len(self._start) < NOTCH_START_SAMPLES:
            self._start.append(point)
            if len(self._start) == NOTCH_START_SAMPLES:
                start = np.array(self._start)
                slope, intercept = np.polyfit(np.arange(len(start)), start, 1)
                self._notch.reset(intercept + slope * (len(start) - 1), slope)
            return point
        return self._notch.step(point)

    @property
    def notch_settled(self) -> bool:
        """True once the notch filters run (False while starting after a gap, or without them)."""
        return self._notch is not None and len(self._start) >= NOTCH_START_SAMPLES
