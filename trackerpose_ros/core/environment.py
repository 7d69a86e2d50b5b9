"""The true air and light around the rig as functions of scenario time, and their sensors.

Every quantity ``q`` (temperature, pressure, relative humidity, illuminance at the PSD) follows
the same profile of scenario time ``tau_s``:

    q(τ) = base + drift · τ + amplitude · sin(2π τ / period) + step · [τ ≥ step_time]

Relative humidity is clipped to 0…1 (saturation) and illuminance to ≥ 0. CO₂ is constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import ArrayLike

from trackerpose_ros.core.params import param, validate


class AirState(NamedTuple):
    """Air and light at one instant (or arrays over instants)."""

    temperature_c: np.ndarray | float
    pressure_pa: np.ndarray | float
    relative_humidity: np.ndarray | float
    co2_ppm: np.ndarray | float
    illuminance_lx: np.ndarray | float


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class EnvironmentParams:
    """The true environment (YAML prefix ``environment.``, shared by every node)."""

    # Reference conditions of the nominal index (CONTRACT.md): 20 °C, 101 325 Pa, 50 % RH.
    temperature_c: float = param(20.0, 'air temperature at tau = 0', 'degC',
                                 low=-40.0, high=100.0)
    temperature_drift_c_per_s: float = param(0.0, 'linear temperature drift', 'degC/s',
                                             low=-1.0, high=1.0)
    temperature_sine_amplitude_c: float = param(0.0, 'temperature sine amplitude', 'degC',
                                                low=0.0, high=50.0)
    temperature_sine_period_s: float = param(600.0, 'temperature sine period', 's',
                                             low=1e-3, high=1e7)
    temperature_step_c: float = param(0.0, 'temperature step height', 'degC',
                                      low=-50.0, high=50.0)
    temperature_step_time_s: float = param(0.0, 'scenario time of the temperature step', 's',
                                           low=0.0, high=1e7)
    pressure_pa: float = param(101325.0, 'air pressure at tau = 0', 'Pa', low=10e3, high=140e3)
    pressure_drift_pa_per_s: float = param(0.0, 'linear pressure drift', 'Pa/s',
                                           low=-1e3, high=1e3)
    pressure_sine_amplitude_pa: float = param(0.0, 'pressure sine amplitude', 'Pa',
                                              low=0.0, high=50e3)
    pressure_sine_period_s: float = param(600.0, 'pressure sine period', 's',
                                          low=1e-3, high=1e7)
    pressure_step_pa: float = param(0.0, 'pressure step height', 'Pa', low=-50e3, high=50e3)
    pressure_step_time_s: float = param(0.0, 'scenario time of the pressure step', 's',
                                        low=0.0, high=1e7)
    relative_humidity: float = param(0.5, 'relative humidity at tau = 0 (fraction)', '',
                                     low=0.0, high=1.0)
    relative_humidity_drift_per_s: float = param(0.0, 'linear relative-humidity drift', '1/s',
                                                 low=-1.0, high=1.0)
    relative_humidity_sine_amplitude: float = param(0.0, 'relative-humidity sine amplitude', '',
                                                    low=0.0, high=1.0)
    relative_humidity_sine_period_s: float = param(600.0, 'relative-humidity sine period', 's',
                                                   low=1e-3, high=1e7)
    relative_humidity_step: float = param(0.0, 'relative-humidity step height', '',
                                          low=-1.0, high=1.0)
    relative_humidity_step_time_s: float = param(0.0, 'scenario time of the humidity step', 's',
                                                 low=0.0, high=1e7)
    # Ciddor's (1996) standard air and the NIST calculator's default: 450 µmol/mol.
    co2_ppm: float = param(450.0, 'CO2 mole fraction', 'umol/mol', low=0.0, high=2000.0)
    # EN 12464-1: 500 lx maintained illuminance for offices and fine industrial work.
    illuminance_lx: float = param(500.0, 'ambient illuminance at the PSD at tau = 0', 'lx',
                                  low=0.0, high=2e5)
    illuminance_drift_lx_per_s: float = param(0.0, 'linear illuminance drift', 'lx/s',
                                              low=-1e4, high=1e4)
    illuminance_sine_amplitude_lx: float = param(0.0, 'illuminance sine amplitude', 'lx',
                                                 low=0.0, high=2e5)
    illuminance_sine_period_s: float = param(600.0, 'illuminance sine period', 's',
                                             low=1e-3, high=1e7)
    illuminance_step_lx: float = param(0.0, 'illuminance step height', 'lx',
                                       low=-2e5, high=2e5)
    illuminance_step_time_s: float = param(0.0, 'scenario time of the illuminance step', 's',
                                           low=0.0, high=1e7)

    def __post_init__(self) -> None:
        validate(self)


def profile(tau_s: ArrayLike, base: float, drift_per_s: float, sine_amplitude: float,
            sine_period_s: float, step: float, step_time_s: float) -> np.ndarray:
    """``base + drift·τ + amplitude·sin(2πτ/period) + step·[τ ≥ step_time]``."""
    tau = np.asarray(tau_s, dtype=float)
    return (base + drift_per_s * tau + sine_amplitude * np.sin(2.0 * np.pi * tau / sine_period_s)
            + step * (tau >= step_time_s))


def _out(value: np.ndarray) -> np.ndarray | float:
    return value if np.ndim(value) else float(value)


def air_state(params: EnvironmentParams, tau_s: np.ndarray | float) -> AirState:
    """The true air and light at scenario time(s) ``tau_s`` [s] (arrays broadcast)."""
    p = params
    temperature = profile(tau_s, p.temperature_c, p.temperature_drift_c_per_s,
                          p.temperature_sine_amplitude_c, p.temperature_sine_period_s,
                          p.temperature_step_c, p.temperature_step_time_s)
    pressure = profile(tau_s, p.pressure_pa, p.pressure_drift_pa_per_s,
                       p.pressure_sine_amplitude_pa, p.pressure_sine_period_s,
                       p.pressure_step_pa, p.pressure_step_time_s)
    humidity = profile(tau_s, p.relative_humidity, p.relative_humidity_drift_per_s,
                       p.relative_humidity_sine_amplitude, p.relative_humidity_sine_period_s,
                       p.relative_humidity_step, p.relative_humidity_step_time_s)
    illuminance = profile(tau_s, p.illuminance_lx, p.illuminance_drift_lx_per_s,
                          p.illuminance_sine_amplitude_lx, p.illuminance_sine_period_s,
                          p.illuminance_step_lx, p.illuminance_step_time_s)
    return AirState(temperature_c=_out(temperature), pressure_pa=_out(pressure),
                    relative_humidity=_out(np.clip(humidity, 0.0, 1.0)),
                    co2_ppm=_out(np.full(np.shape(temperature), p.co2_ppm)),
                    illuminance_lx=_out(np.maximum(illuminance, 0.0)))


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class EnvironmentSensorParams:
    """Weather station at the tracker and lux meter at the PSD (environment_sensors node)."""

    # Vaisala PTB330 (the barometer module of the PTU300): maximum measurement rate 10 Hz.
    rate_hz: float = param(10.0, 'sampling rate of every environment sensor', 'Hz',
                           low=0.01, high=1000.0)
    # Pt100 class A probe (IEC 60751) on a 4-wire readout: noise assumed 0.01 °C (the ±0.15 °C
    # class tolerance is a fixed calibration offset, not noise); 0.01 °C output resolution.
    temperature_noise_c: float = param(0.01, 'temperature sensor noise sigma', 'degC',
                                       low=0.0, high=10.0)
    temperature_resolution_c: float = param(0.01, 'temperature reading resolution', 'degC',
                                            low=1e-6, high=10.0)
    # Vaisala PTB330 class A: repeatability ±0.03 hPa, resolution 0.01 hPa.
    pressure_noise_pa: float = param(3.0, 'pressure sensor noise sigma', 'Pa',
                                     low=0.0, high=1e4)
    pressure_resolution_pa: float = param(1.0, 'pressure reading resolution', 'Pa',
                                          low=1e-6, high=1e4)
    # Vaisala PTU300 HUMICAP: output resolution 0.1 %RH (user's guide, serial output format);
    # short-term noise assumed 0.1 %RH (its accuracy, ±1 %RH, is mostly calibration offset).
    relative_humidity_noise: float = param(0.001, 'humidity sensor noise sigma (fraction)', '',
                                           low=0.0, high=1.0)
    relative_humidity_resolution: float = param(0.001, 'humidity reading resolution (fraction)',
                                                '', low=1e-6, high=1.0)
    # ROHM BH1750FVI ambient light sensor: 1 lx resolution in its high-resolution mode;
    # noise assumed 0.5 lx.
    illuminance_noise_lx: float = param(0.5, 'illuminance sensor noise sigma', 'lx',
                                        low=0.0, high=1e4)
    illuminance_resolution_lx: float = param(1.0, 'illuminance reading resolution', 'lx',
                                             low=1e-6, high=1e4)
    # Calibration offsets (systematic; 0: a freshly calibrated station): the dominant residual of
    # air compensation. Class A Pt100 ±0.15 °C (IEC 60751), PTB330 class A ±15 Pa (±0.15 hPa),
    # PTU300 HUMICAP ±1 %RH (Vaisala data sheets) are typical magnitudes.
    temperature_offset_c: float = param(0.0, 'temperature sensor calibration offset', 'degC',
                                        low=-10.0, high=10.0)
    pressure_offset_pa: float = param(0.0, 'pressure sensor calibration offset', 'Pa',
                                      low=-1e4, high=1e4)
    relative_humidity_offset: float = param(0.0, 'humidity sensor calibration offset (fraction)',
                                            '', low=-1.0, high=1.0)
    # No CO2 sensor: the reading carries the value the compensation assumes (Ciddor reference).
    assumed_co2_ppm: float = param(450.0, 'CO2 mole fraction reported (not measured)',
                                   'umol/mol', low=0.0, high=2000.0)

    def __post_init__(self) -> None:
        validate(self)


def _reading(rng: np.random.Generator, value: np.ndarray | float, noise: float,
             resolution: float) -> np.ndarray:
    noisy = np.asarray(value, dtype=float) + noise * rng.standard_normal(np.shape(value))
    return resolution * np.round(noisy / resolution)


class EnvironmentSensors:
    """Noisy, quantised readings of the air and light.

    Parameters
    ----------
    params : EnvironmentSensorParams
        Noise, resolution and the assumed CO₂.
    rng : numpy.random.Generator
        Source of the sensor noise.
    """

    def __init__(self, params: EnvironmentSensorParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng

    def measure(self, air: AirState) -> AirState:
        """Readings of ``air`` (scalars or arrays): the value plus the sensor's calibration
        offset and noise, quantised; humidity clipped to 0…1, light to ≥ 0."""
        p, rng = self.params, self._rng
        temperature = _reading(rng, np.add(air.temperature_c, p.temperature_offset_c),
                               p.temperature_noise_c, p.temperature_resolution_c)
        pressure = _reading(rng, np.add(air.pressure_pa, p.pressure_offset_pa),
                            p.pressure_noise_pa, p.pressure_resolution_pa)
        humidity = _reading(rng, np.add(air.relative_humidity, p.relative_humidity_offset),
                            p.relative_humidity_noise, p.relative_humidity_resolution)
        illuminance = _reading(rng, air.illuminance_lx, p.illuminance_noise_lx,
                               p.illuminance_resolution_lx)
        return AirState(temperature_c=_out(temperature), pressure_pa=_out(pressure),
                        relative_humidity=_out(np.clip(humidity, 0.0, 1.0)),
                        co2_ppm=_out(np.full(np.shape(temperature), p.assumed_co2_ppm)),
                        illuminance_lx=_out(np.maximum(illuminance, 0.0)))
