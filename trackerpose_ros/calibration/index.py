"""``trackerpose calibrate index``: the paper's regression of the distance bias over the air.

The SMR sits in a fixed nest ~10 m away while temperature, pressure and humidity change over
the calibration range (three sines of different periods, so the terms are not confounded); the
air readings (10 Hz, hardware-stamped) are interpolated to each raw distance's stamp, and
``core.regression_index.fit_regression`` fits the bias polynomial (the nest distance is a free
constant of the fit, so no reference length is needed). Pairing each distance with the latest
reading instead, as the compensator must at run time, lags by 50 ms on average: in a trial run
at 0.3 K/s that put the degree-2 model 0.33 ppm off Ciddor at the corners of the range, against
0.016 ppm with interpolated readings.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from trackerpose_ros.calibration.common import (
    ProcedureResult,
    add_common_arguments,
    floats,
    run_procedure,
)
from trackerpose_ros.calibration.measure import NestSession, calibration_params
from trackerpose_ros.core.compensation import (
    NOMINAL_CONDITIONS,
    Calibration,
    IndexRegressionCalibration,
)
from trackerpose_ros.core.environment import EnvironmentParams
from trackerpose_ros.core.params import param, validate
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_index,
)
from trackerpose_ros.core.regression_index import fit_regression, relative_bias

NAME = 'index'
HELP = "regression of the distance bias over (T, p, RH): the paper's alternative to Ciddor"
QUICK_DURATION_S = 20.0
REFERENCE = tuple(NOMINAL_CONDITIONS[q] for q in ('temperature', 'pressure', 'humidity'))


@dataclass(frozen=True)
class IndexProcedure:
    """The calibration run: nest, duration and the air's range."""

    nest_m: tuple = param((9.9, 1.0, -0.9), 'fixed nest in tracker (≈10 m away)', 'm',
                          low=-100.0, high=100.0, length=3)
    duration_s: float = param(120.0, 'length of the run', 's', low=1.0, high=1e6)
    # 100 points/s are ten per air reading: plenty for a fit to 10 Hz inputs.
    trigger_rate_hz: float = param(100.0, 'tracker rate of the run', 'Hz', low=10.0,
                                   high=20000.0)
    degree: int = param(2, 'polynomial degree', low=1, high=2)
    # A little beyond the errors scenario's ±5 K, ±20 hPa and 20–80 % RH.
    temperature_amplitude_c: float = param(6.0, 'temperature swing about 20 degC', 'degC',
                                           low=0.0, high=40.0)
    pressure_amplitude_pa: float = param(2500.0, 'pressure swing about 101325 Pa', 'Pa',
                                         low=0.0, high=30e3)
    humidity_amplitude: float = param(0.35, 'relative-humidity swing about 0.5', '', low=0.0,
                                      high=0.5)

    def __post_init__(self) -> None:
        validate(self)


def calibration_air(procedure: IndexProcedure, duration_s: float,
                    base: EnvironmentParams) -> EnvironmentParams:
    """The calibration run's air: sines of 1, 1/3.3 and 1/7.1 of the run about the nominal
    (the condition number of the 9 regressors is 22 over the run)."""
    return dataclasses.replace(
        base, temperature_c=REFERENCE[0], temperature_drift_c_per_s=0.0,
        temperature_sine_amplitude_c=procedure.temperature_amplitude_c,
        temperature_sine_period_s=duration_s, temperature_step_c=0.0,
        pressure_pa=REFERENCE[1], pressure_drift_pa_per_s=0.0,
        pressure_sine_amplitude_pa=procedure.pressure_amplitude_pa,
        pressure_sine_period_s=duration_s / 3.3, pressure_step_pa=0.0,
        relative_humidity=REFERENCE[2], relative_humidity_drift_per_s=0.0,
        relative_humidity_sine_amplitude=procedure.humidity_amplitude,
        relative_humidity_sine_period_s=duration_s / 7.1, relative_humidity_step=0.0)


def interpolated_readings(env_stamps_s: np.ndarray, readings: np.ndarray,
                          stamps_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Readings (n, 3) interpolated to ``stamps_s``, and which stamps lie between two readings."""
    inside = (stamps_s >= env_stamps_s[0]) & (stamps_s <= env_stamps_s[-1])
    values = np.column_stack([np.interp(stamps_s, env_stamps_s, readings[:, i])
                              for i in range(readings.shape[1])])
    return inside, values


def calibrate(config: Mapping[str, Any], calibration: Calibration, quick: bool = False,
              procedure: IndexProcedure = IndexProcedure()) -> ProcedureResult:
    duration_s = min(procedure.duration_s, QUICK_DURATION_S) if quick else procedure.duration_s
    base = calibration_params(config)
    air = calibration_air(procedure, duration_s, base.scenario.environment)
    params = calibration_params(config, procedure.trigger_rate_hz, air)
    session = NestSession(params, procedure.nest_m)
    session.dwell(duration_s, settle_s=0.0)
    stamps, spherical = (session.recording.stamps('/tracker/spherical'),
                         session.recording.values('/tracker/spherical'))
    env = session.recording.signals['/env'][1]
    readings = np.array([[a.temperature_c, a.pressure_pa, a.relative_humidity] for a in env])
    keep, paired = interpolated_readings(session.recording.stamps('/env'), readings, stamps)
    fit = fit_regression(paired[keep, 0], paired[keep, 1], paired[keep, 2],
                         spherical[keep, 0], procedure.degree, REFERENCE)
    seen = paired[keep]
    section = IndexRegressionCalibration(
        degree=procedure.degree, reference=REFERENCE, coefficients=floats(fit.coefficients),
        coefficient_sigma=floats(fit.coefficient_sigma), residual_rms=float(fit.residual_rms),
        temperature_range_c=floats((seen[:, 0].min(), seen[:, 0].max())),
        pressure_range_pa=floats((seen[:, 1].min(), seen[:, 1].max())),
        humidity_range=floats((seen[:, 2].min(), seen[:, 2].max())))
    deviation = model_deviation(section, procedure)
    summary = (f'degree {procedure.degree}, residual {fit.residual_rms * 1e9:.1f} ppb RMS; '
               f'largest deviation from Ciddor over the range {deviation * 1e9:.1f} ppb')
    return ProcedureResult(section, summary, {'fit': fit, 'readings': paired[keep],
                                              'raw_distance_m': spherical[keep, 0],
                                              'max_deviation_from_ciddor': deviation})


def model_deviation(section: IndexRegressionCalibration, procedure: IndexProcedure,
                    points: int = 9) -> float:
    """Largest |regression − (n/n0 − 1)| over a grid of the calibrated range (relative)."""
    t = REFERENCE[0] + np.linspace(-1, 1, points) * procedure.temperature_amplitude_c
    p = REFERENCE[1] + np.linspace(-1, 1, points) * procedure.pressure_amplitude_pa
    rh = REFERENCE[2] + np.linspace(-1, 1, points) * procedure.humidity_amplitude
    grid = [g.ravel() for g in np.meshgrid(t, p, rh, indexing='ij')]
    physical = ciddor_index(HENE_VACUUM_WAVELENGTH_M, *grid, 450.0) / NOMINAL_REFRACTIVE_INDEX - 1.0
    model = relative_bias(section.coefficients, section.degree, section.reference, *grid)
    return float(np.max(np.abs(model - physical)))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return run_procedure(args, NAME, calibrate)
