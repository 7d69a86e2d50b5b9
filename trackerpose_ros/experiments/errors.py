"""Experiment ``errors``: the paper's systematic errors and their layered compensation (§6.2).

Everything runs on the offline runner with the devices of the nodes and the compensator block
of ``environment_compensator``, on ``config/rig.yaml`` + ``config/scenarios/errors.yaml``:

1. the calibration chain of ``trackerpose calibrate all`` on the errors scenario, each result
   set against the injected value (the emulator knows it) and its stated uncertainty;
2. the robot's trajectory with every error at once (Figs. 10–12): raw, index only, all layers
   and all but one layer, against the truth; the conversion error against an added angle error
   with and without re-calibration (Fig. 11);
3. an SMR in a nest 10 m away under the scenario's ±5 K / ±20 hPa / 20–80 % RH air, one
   temperature period compressed to ``drift`` seconds (Fig. 6), and a humidity ramp from 20 to
   80 % (Fig. 21): ideal sensors (the true air at each reading), the rig's sensors, and the
   regression model;
4. a static SMR under a light step, with and without the interference filter (Fig. 19);
5. the sphere deviation over trials (Fig. 8): its distribution, and calibrated trials.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from trackerpose_ros.calibration import coordinates, illumination, index, sphere, vibration
from trackerpose_ros.calibration.cli import CHAIN
from trackerpose_ros.calibration.common import parked_smr_m
from trackerpose_ros.calibration.measure import NestSession, calibration_params, replay
from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.compensation import Calibration, CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.environment import EnvironmentParams, air_state
from trackerpose_ros.core.error_models import ErrorParams, sample_sphere_deviation_m
from trackerpose_ros.core.psd import PsdParams, ambient_current_a, signal_current_a
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_index,
)
from trackerpose_ros.core.registration import fit_alignment
from trackerpose_ros.core.regression_index import fit_regression
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.spherical import beam_basis, cartesian_to_spherical
from trackerpose_ros.experiments.errors_figure import comparisons, draw
from trackerpose_ros.experiments.registry import ExperimentResult, experiment
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params

PROCEDURES = {m.NAME: m for m in (vibration, sphere, coordinates, illumination, index)}
# A nest 10 m from the tracker (paper Fig. 6: "the true distance remains approximately 10 m").
NEST_10M = 10.0 * np.array([0.99, 0.1, -0.09]) / np.linalg.norm([0.99, 0.1, -0.09])
# "Recovered within the uncertainty": |recovered − injected| ≤ 3 σ.
COVERAGE = 3.0
# Sensor accuracy as fixed offsets (the emulated sensors have noise only): Pt100 class A
# ±0.15 °C (IEC 60751), Vaisala PTB330 class A ±0.10 hPa at 20 °C, PTU300 ±1 %RH.
SENSOR_ACCURACY = (0.15, 10.0, 0.01)
# Run lengths [s] (full, quick); the layered errors are evaluated after the notch has settled.
DURATIONS = {'layered': (20.0, 3.0), 'settle': (2.0, 1.0), 'drift': (300.0, 20.0),
             'humidity': (120.0, 10.0), 'light': (6.0, 1.0)}
# The distance studies' point rate [Hz] (distance_study): a 1 s running mean is this long.
DRIFT_RATE_HZ = 100
SPHERE_TRIALS = (20, 2)
SPHERE_POPULATION = 2000
# Extra angle errors of the conversion sweep (Fig. 11) [rad].
ANGLE_ERRORS_RAD = np.linspace(0.0, 100e-6, 6)


def scenario_config(seed: int) -> dict[str, Any]:
    """``rig.yaml`` + the errors scenario, with the experiment's seed."""
    config = apply_scenario(load_rig_config(default_config_path()), 'errors')
    return apply_set(config, [f'all.seed={seed}'])


def only_errors(config: dict[str, Any], **keep: Any) -> dict[str, Any]:
    """``config`` with no injected error except the ``errors.`` fields in ``keep``."""
    items = []
    for name, value in dataclasses.asdict(ErrorParams(**keep)).items():
        items.append(f'all.errors.{name}={list(value) if isinstance(value, tuple) else value}')
    return apply_set(config, items)


def with_environment(config: dict[str, Any], environment: EnvironmentParams) -> dict[str, Any]:
    """``config`` with the true air and light replaced."""
    return apply_set(config, [f'all.environment.{k}={v}'
                              for k, v in dataclasses.asdict(environment).items()])


def rms_um(error_m: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.atleast_2d(error_m) ** 2, axis=1))) * 1e6)


def truth_at(recording: Recording, stamps_s: np.ndarray) -> np.ndarray:
    """True SMR centres at the given stamps (trigger instants)."""
    truth_stamps = recording.stamps('/rig/truth/odom')
    return recording.values('/rig/truth/odom')[np.searchsorted(truth_stamps, stamps_s - 1e-9)]


def compensated(recording: Recording, calibration: Calibration, rate_hz: float,
                params: CompensatorParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    return replay(recording, EnvironmentCompensator(params or CompensatorParams(), calibration,
                                                    rate_hz))


def with_spherical(recording: Recording, offset: np.ndarray) -> Recording:
    """The air readings and the spherical samples plus ``offset`` (an added reading error)."""
    stamps, values = recording.signals['/tracker/spherical']
    return Recording({'/env': recording.signals['/env'],
                      '/tracker/spherical': (stamps, [v + offset for v in values])})


def with_true_air(recording: Recording, scenario: Scenario, start_time_s: float) -> Recording:
    """The spherical samples with ideal air readings: the true air at each reading's stamp."""
    stamps, readings = recording.signals['/env']
    ideal = [scenario.air(s - start_time_s)._replace(illuminance_lx=r.illuminance_lx)
             for s, r in zip(stamps, readings, strict=True)]
    return Recording({'/env': (stamps, ideal),
                      '/tracker/spherical': recording.signals['/tracker/spherical']})


# --- 1. calibration chain -------------------------------------------------------------------

def calibrate_chain(config: dict[str, Any], quick: bool) -> tuple[Calibration, dict]:
    calibration, results = Calibration(), {}
    for name in CHAIN:
        result = PROCEDURES[name].calibrate(config, calibration, quick)
        calibration = dataclasses.replace(calibration, **{name: result.section})
        results[name] = result
    return calibration, results


def light_bias_m(centroid_m: np.ndarray, psd: PsdParams, levels_lx: np.ndarray) -> np.ndarray:
    """Lateral bias (n, 2) of the reading: ``c · I_a / (I_s + I_a) / (2 g)`` (error_models)."""
    ratio = np.array([ambient_current_a(e, psd) / signal_current_a(psd) for e in levels_lx])
    return np.outer(ratio / (1.0 + ratio), centroid_m) / (2.0 * psd.receiver_gain)


def recovery(config: dict[str, Any], calibration: Calibration, results: dict) -> dict[str, Any]:
    """Each calibrated parameter beside the injected one, its uncertainty and the verdict."""
    params = rig_params(config)
    errors = params.scenario.errors

    def row(injected: Any, recovered: Any, sigma: Any) -> dict[str, Any]:
        injected, recovered, sigma = (np.atleast_1d(np.asarray(v, dtype=float))
                                      for v in (injected, recovered, sigma))
        return {'injected': injected, 'recovered': recovered, 'sigma': sigma,
                'within': bool(np.all(np.abs(recovered - injected) <= COVERAGE * sigma))}

    c, light = calibration.coordinates, calibration.illumination
    # The azimuth encoder offset is a rotation about z: the fit returns R_m · R_z(−b_az).
    rotation = (Rotation.from_rotvec(errors.base_rotation_rad)
                * Rotation.from_rotvec([0.0, 0.0, -errors.encoder_bias_azimuth_rad]))
    expected_light = light_bias_m(np.asarray(errors.ambient_centroid_m), params.psd,
                                  np.asarray(light.illuminance_lx))
    sigma_light = results['illumination'].data['sigma_m']
    return {
        'vibration_frequencies_hz': row(errors.vibration_frequencies_hz,
                                        calibration.vibration.frequencies_hz,
                                        calibration.vibration.frequency_sigma_hz),
        'sphere_offset_m': row(Scenario(params.scenario).errors.sphere_deviation_m,
                               calibration.sphere.offset_m, calibration.sphere.uncertainty_m),
        'elevation_bias_rad': row(errors.encoder_bias_elevation_rad, c.elevation_bias_rad,
                                  c.sigma[0]),
        'rotation_vector_rad': row(rotation.as_rotvec(), c.rotation_vector_rad, c.sigma[1:4]),
        'translation_m': row(errors.base_translation_m, c.translation_m, c.sigma[4:]),
        'illumination_bias_m': row((expected_light - expected_light[0]).ravel(),
                                   np.column_stack([light.bias_h_m, light.bias_v_m]).ravel(),
                                   sigma_light.ravel()),
    }


# --- 2. the layered compensation on the trajectory ------------------------------------------

def layered(config: dict[str, Any], calibration: Calibration, quick: bool,
            coordinate_data: dict) -> dict[str, Any]:
    params = rig_params(config)
    rate = params.scenario.timing.trigger_rate_hz
    duration = DURATIONS['layered'][quick]
    recording = Recording()
    stage = CompensatorStage(EnvironmentCompensator(CompensatorParams(), calibration, rate),
                             recording)
    Rig(params, stages=[stage]).run(duration + DURATIONS['settle'][quick], recording=recording)
    start = params.scenario.timing.start_time_s + DURATIONS['settle'][quick]
    stamps = recording.stamps('/tracker/point')
    keep = stamps >= start
    truth = truth_at(recording, stamps[keep])
    spherical = recording.values('/tracker/spherical')[keep]
    raw = np.array([spherical_point(s) for s in spherical])
    errors = {'raw': raw - truth, 'all layers': recording.values('/tracker/point')[keep] - truth}
    variants = {'index only': Calibration()}
    variants.update({f'all but {name}': dataclasses.replace(calibration, **{name: None})
                     for name in ('vibration', 'sphere', 'coordinates', 'illumination')})
    for label, variant in variants.items():
        s, p = compensated(recording, variant, rate)
        errors[label] = p[s >= start] - truth
    out = {'stamps_s': stamps[keep] - params.scenario.timing.start_time_s, 'errors': errors,
           'rms_um': {k: rms_um(v) for k, v in errors.items()},
           'mean_error_um': {k: (v.mean(axis=0) * 1e6) for k, v in errors.items()},
           'distance_m': [float(np.linalg.norm(truth, axis=1).min()),
                          float(np.linalg.norm(truth, axis=1).max())]}
    out['reduction'] = out['rms_um']['raw'] / out['rms_um']['all layers']
    out['conversion'] = conversion_sweep(recording, calibration, coordinate_data, rate, start)
    return out


def spherical_point(spherical: np.ndarray) -> np.ndarray:
    """The raw point: the spherical reading converted as measured (nominal index, no model)."""
    distance, az, el = spherical
    return distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def conversion_sweep(recording: Recording, calibration: Calibration, data: dict, rate: float,
                     start: float) -> dict[str, Any]:
    """Fig. 11: x/y conversion error against an extra angle error on both encoders, with the
    calibration of the scenario (mapping unaware of it) and re-calibrated on the same nests."""
    base = dataclasses.replace(calibration, vibration=None)
    before, after = [], []
    for extra in ANGLE_ERRORS_RAD:
        offset = np.array([0.0, extra, extra])
        shifted = with_spherical(recording, offset)
        fit = fit_alignment(data['readings'] + offset, data['reference_m'], data['sigma_m'])
        refit = dataclasses.replace(base, coordinates=dataclasses.replace(
            calibration.coordinates, elevation_bias_rad=float(fit.elevation_bias_rad),
            rotation_vector_rad=tuple(float(v) for v in fit.rotation_vector_rad),
            translation_m=tuple(float(v) for v in fit.translation_m)))
        for cal, out in ((base, before), (refit, after)):
            s, p = compensated(shifted, cal, rate)
            error = p[s >= start] - truth_at(recording, s[s >= start])
            out.append(np.sqrt(np.mean(error[:, :2] ** 2, axis=0)) * 1e6)
    before, after = np.array(before), np.array(after)
    slope = np.polyfit(ANGLE_ERRORS_RAD * 1e6, np.hypot(before[:, 0], before[:, 1]), 1)[0]
    return {'angle_error_urad': ANGLE_ERRORS_RAD * 1e6, 'before_xy_um': before,
            'after_xy_um': after, 'slope_um_per_urad': float(slope)}


# --- 3. air: drift at 10 m (Fig. 6) and humidity (Fig. 21) ----------------------------------

def drift_air(config: dict[str, Any], period_s: float) -> EnvironmentParams:
    """The scenario's air with one temperature period compressed to ``period_s``."""
    env = rig_params(config).scenario.environment
    scale = period_s / env.temperature_sine_period_s
    return dataclasses.replace(
        env, temperature_sine_period_s=period_s,
        pressure_sine_period_s=env.pressure_sine_period_s * scale,
        relative_humidity_sine_period_s=env.relative_humidity_sine_period_s * scale)


def distance_study(config: dict[str, Any], air: EnvironmentParams, duration_s: float,
                   regression: Calibration | None) -> dict[str, Any]:
    """A nest at 10 m under ``air``: distance errors raw, ideal sensors, rig sensors, regression.

    No other error is injected; the tracker runs at 100 points/s (air readings at 10 Hz).
    """
    clean = with_environment(only_errors(config), air)
    params = calibration_params(clean, trigger_rate_hz=float(DRIFT_RATE_HZ))
    session = NestSession(params, NEST_10M)
    session.dwell(duration_s, settle_s=0.0)
    recording, rate = session.recording, session.rate_hz
    start = params.scenario.timing.start_time_s
    true_m = float(np.linalg.norm(NEST_10M))
    stamps = recording.stamps('/tracker/spherical')
    out = {'time_s': stamps - start, 'raw_um': (recording.values('/tracker/spherical')[:, 0]
                                                - true_m) * 1e6}
    runs = {'ideal sensors': (with_true_air(recording, session.scenario, start), None),
            'rig sensors': (recording, None)}
    if regression is not None:
        runs['regression'] = (recording, CompensatorParams(index_model='regression'))
    for label, (rec, cparams) in runs.items():
        s, p = compensated(rec, regression or Calibration(), rate, cparams)
        out[f'{label}_um'] = (np.linalg.norm(p, axis=1) - true_m) * 1e6
    air_true = air_state(session.scenario.params.environment, stamps - start)
    out.update(temperature_c=np.asarray(air_true.temperature_c),
               pressure_pa=np.asarray(air_true.pressure_pa),
               humidity=np.asarray(air_true.relative_humidity))
    return out


def running_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Means of ``window`` consecutive values (the whole windows only)."""
    return np.convolve(values, np.full(window, 1.0 / window), mode='valid')


def systematic_um(values_um: np.ndarray, key: np.ndarray, bins: int = 10) -> float:
    """Largest |mean| of ``values`` in equal-count bins of ``key`` (the systematic part)."""
    order = np.argsort(key)
    return float(max(abs(chunk.mean()) for chunk in np.array_split(values_um[order], bins)))


def sensor_accuracy_um(distance_m: float = 10.0) -> dict[str, float]:
    """Distance error at ``distance_m`` of the sensors' accuracy as fixed offsets (Ciddor)."""
    nominal = (20.0, 101325.0, 0.5)
    out = {}
    for i, name in enumerate(('temperature', 'pressure', 'humidity')):
        shifted = list(nominal)
        shifted[i] += SENSOR_ACCURACY[i]
        n = ciddor_index(HENE_VACUUM_WAVELENGTH_M, *shifted, 450.0)
        out[name] = float(abs(n / NOMINAL_REFRACTIVE_INDEX - 1.0) * distance_m * 1e6)
    out['combined'] = float(np.sqrt(sum(v * v for v in out.values())))
    return out


# --- 4. light (Fig. 19) ------------------------------------------------------------------------

def light_study(config: dict[str, Any], quick: bool) -> dict[str, Any]:
    """A static SMR under a light step 200 → 2000 lx, with and without the filter.

    Only the ambient-light error is injected; each configuration gets its own bias map.
    """
    duration = DURATIONS['light'][quick]
    centroid = rig_params(config).scenario.errors.ambient_centroid_m
    step = EnvironmentParams(illuminance_lx=200.0, illuminance_step_lx=1800.0,
                             illuminance_step_time_s=duration / 2.0)
    nest = parked_smr_m(config)
    _, az, el = cartesian_to_spherical(nest)
    _, h, v = beam_basis(az, el)
    out = {}
    for filtered in (True, False):
        setup = apply_set(only_errors(config, ambient_centroid_m=centroid),
                          [f'psd_adc_emulator.psd.interference_filter={str(filtered).lower()}'])
        mapped = illumination.calibrate(setup, Calibration(), quick).section
        session = NestSession(calibration_params(with_environment(setup, step)), nest)
        session.dwell(duration, settle_s=0.0)
        start = session.rig.params.scenario.timing.start_time_s
        label = 'filter' if filtered else 'no filter'
        for name, cal in (('raw', Calibration()), ('compensated',
                                                   Calibration(illumination=mapped))):
            s, p = session.points(cal)
            lateral = (p - nest) @ np.column_stack([h, v])
            out[f'{label} {name}'] = {'time_s': s - start, 'lateral_um': lateral * 1e6}
        expected = light_bias_m(np.asarray(centroid), session.rig.params.psd,
                                np.array([0.0, 200.0, 2000.0]))
        out[f'{label} expected_um'] = (expected[2] - expected[1]) * 1e6
    return out


def step_size_um(series: dict[str, np.ndarray]) -> float:
    """Lateral shift across the light step: mean after minus mean before (norm)."""
    t, lateral = series['time_s'], series['lateral_um']
    middle = 0.5 * (t[0] + t[-1])
    return float(np.linalg.norm(lateral[t > middle + 0.1].mean(axis=0)
                                - lateral[t < middle - 0.1].mean(axis=0)))


# --- 5. sphere trials (Fig. 8) ---------------------------------------------------------------

def sphere_trials(config: dict[str, Any], seed: int, quick: bool) -> dict[str, Any]:
    errors = rig_params(config).scenario.errors
    population = np.array([sample_sphere_deviation_m(errors, block_rng(seed + i, 'target_sphere'))
                           for i in range(SPHERE_POPULATION)])
    residuals, uncertainty = [], []
    for i in range(SPHERE_TRIALS[quick]):
        trial = apply_set(config, [f'all.seed={seed + i}'])
        result = sphere.calibrate(trial, Calibration(), quick=True)
        true_m = Scenario(rig_params(trial).scenario).errors.sphere_deviation_m
        residuals.append(result.section.offset_m - true_m)
        uncertainty.append(result.section.uncertainty_m)
    return {'population_m': population, 'residual_m': np.array(residuals),
            'uncertainty_m': np.array(uncertainty)}


# --- the experiment --------------------------------------------------------------------------

@experiment('errors', 'Figs. 6, 8–12, 19, 21: systematic errors of the tracker and their '
            'layered calibration and compensation')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    config = scenario_config(seed)
    calibration, results = calibrate_chain(config, quick)
    recovered = recovery(config, calibration, results)
    index_data = results['index'].data
    linear = fit_regression(*index_data['readings'].T, index_data['raw_distance_m'], 1,
                            calibration.index.reference)
    trajectory = layered(config, calibration, quick, results['coordinates'].data)
    drift = distance_study(config, drift_air(config, DURATIONS['drift'][quick]),
                           DURATIONS['drift'][quick], Calibration(index=calibration.index))
    humid_s = DURATIONS['humidity'][quick]
    humidity = distance_study(config, EnvironmentParams(relative_humidity=0.2,
                                                        relative_humidity_drift_per_s=0.6
                                                        / humid_s), humid_s, None)
    light = light_study(config, quick)
    trials = sphere_trials(config, seed, quick)
    numbers = summarise(recovered, trajectory, drift, humidity, light, trials, results,
                        calibration, linear)
    figures = draw(out_dir, numbers, trajectory, drift, humidity, light, trials,
                   results, calibration, linear)
    return ExperimentResult(numbers=numbers, comparisons=comparisons(numbers),
                            figures=figures)


def summarise(recovered: dict, trajectory: dict, drift: dict, humidity: dict, light: dict,
              trials: dict, results: dict, calibration: Calibration, linear) -> dict[str, Any]:
    noise_um = drift['rig sensors_um'] - drift['ideal sensors_um']
    raw_vs_humidity = np.polyfit(humidity['humidity'], humidity['raw_um'], 1)
    return {
        'calibration': recovered,
        'calibration_summaries': {name: r.summary for name, r in results.items()},
        'layered': {k: trajectory[k] for k in ('rms_um', 'mean_error_um', 'reduction',
                                               'distance_m')},
        'conversion': {k: trajectory['conversion'][k] for k in
                       ('slope_um_per_urad', 'angle_error_urad', 'before_xy_um',
                        'after_xy_um')},
        'drift_10m': {
            # Of the 1 s running mean: the IFM's white noise (1.2 µm) would add to a sample's.
            'raw_peak_um': float(np.max(np.abs(running_mean(drift['raw_um'], DRIFT_RATE_HZ)))),
            'temperature_range_c': [float(drift['temperature_c'].min()),
                                    float(drift['temperature_c'].max())],
            'pressure_range_pa': [float(drift['pressure_pa'].min()),
                                  float(drift['pressure_pa'].max())],
            'humidity_range': [float(drift['humidity'].min()), float(drift['humidity'].max())],
            'ideal_systematic_um': systematic_um(drift['ideal sensors_um'],
                                                 drift['temperature_c']),
            'ideal_rms_um': float(np.sqrt(np.mean(drift['ideal sensors_um'] ** 2))),
            'rig_sensors_systematic_um': systematic_um(drift['rig sensors_um'],
                                                       drift['temperature_c']),
            'rig_sensors_extra_rms_um': float(np.sqrt(np.mean(noise_um ** 2))),
            'regression_systematic_um': systematic_um(drift['regression_um'],
                                                      drift['temperature_c']),
            'sensor_accuracy_offsets_um': sensor_accuracy_um(),
        },
        'index_regression': {
            'degree_2_max_deviation_ppb': float(
                results['index'].data['max_deviation_from_ciddor']) * 1e9,
            'degree_2_coefficients': np.asarray(calibration.index.coefficients),
            'degree_1_coefficients': linear.coefficients,
        },
        'humidity_10m': {
            # A straight line through the raw errors over the 20 → 80 % ramp, read at its ends
            # (the mean of a band would be that of the band's middle).
            'raw_at_20_percent_um': float(np.polyval(raw_vs_humidity, 0.2)),
            'raw_at_80_percent_um': float(np.polyval(raw_vs_humidity, 0.8)),
            'compensated_systematic_um': systematic_um(humidity['rig sensors_um'],
                                                       humidity['humidity']),
        },
        'illumination': {label: {'step_um': step_size_um(light[f'{label} raw']),
                                 'step_compensated_um': step_size_um(light[f'{label} '
                                                                           'compensated']),
                                 'expected_um': light[f'{label} expected_um']}
                         for label in ('filter', 'no filter')},
        'sphere': {
            'population_mean_um': float(trials['population_m'].mean() * 1e6),
            'population_sigma_um': float(trials['population_m'].std() * 1e6),
            'mean_corrected_sigma_um': float(trials['population_m'].std() * 1e6),
            'calibrated_residual_um': trials['residual_m'] * 1e6,
            'calibrated_uncertainty_um': trials['uncertainty_m'] * 1e6,
        },
        'vibration': {'frequencies_hz': np.asarray(calibration.vibration.frequencies_hz),
                      'amplitudes_um': np.asarray(calibration.vibration.amplitudes_m) * 1e6,
                      'rms_without_notch_um': trajectory['rms_um']['all but vibration'],
                      'rms_with_notch_um': trajectory['rms_um']['all layers']},
    }
