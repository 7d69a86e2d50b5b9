"""Experiment ``uncertainty`` (issue 12): the propagated point covariance against Monte Carlo.

At each of ``POINTS`` (1.5–12 m, elevations −12° to +14°) and for each case, many seeded draws
of the core blocks, the head pointed at the SMR and the PSD spot centred: the tracker head's
encoder and interferometer readings (``TrackerHead.encoder_angles_rad``, ``raw_distance_m``;
the ``DistanceMeter`` ADM in ``adm`` mode), the weather station's readings of a fixed air
(``EnvironmentSensors.measure``) and the compensator fed both (``EnvironmentCompensator``).
The spread of the compensated points, per ``tracker`` axis and along the beam, the azimuth and
the elevation directions, is set against the propagated covariance the compensator publishes
(``EnvironmentCompensator.covariance``, ``core.point_uncertainty``). Acceptance: the ratio of the
Monte-Carlo std to the propagated std within 0.8–1.25 on every axis (the three ``tracker`` axes
and the three beam axes: the angle terms dominate x, y, z, the radial axis checks the ranging
and index terms); the mean squared Mahalanobis distance should be 3.

Cases: ``ifm`` (the rig's defaults), ``adm`` (the ADM alone ranges: σ = (a + b L) / 2) and
``coarse_air`` (a hand-held thermo-hygrometer and barometer, 0.5 K / 1 hPa / 5 %RH, so that the
index term outweighs the ranging noise beyond ≈ 2 m).

``--quick`` draws 1000 samples per point instead of 10 000.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from trackerpose_ros.core.compensation import (
    Calibration,
    CompensatorParams,
    EnvironmentCompensator,
    index_factor,
)
from trackerpose_ros.core.distance_modes import DistanceMeter, DistanceModeParams
from trackerpose_ros.core.environment import AirState, EnvironmentSensorParams, EnvironmentSensors
from trackerpose_ros.core.point_uncertainty import PointUncertaintyParams, factor_gradient
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_GROUP_INDEX,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_group_index,
    ciddor_index,
)
from trackerpose_ros.core.spherical import beam_basis, cartesian_to_spherical
from trackerpose_ros.core.tracker_head import TrackerHead, TrackerHeadParams, spherical_measurement
from trackerpose_ros.experiments.registry import ExperimentResult, PaperComparison, experiment

# SMR positions in ``tracker`` [m] spread over the workspace of a robot cell.
POINTS = np.array([[1.5, 0.3, -0.2], [3.0, -1.0, 0.5], [5.0, 2.0, -1.0], [-4.0, 6.0, 1.5],
                   [10.0, 1.0, -0.9], [2.0, -11.0, 2.8]])
# A non-nominal air, so that the index correction is not 1 (CO2 as the compensator assumes).
AIR = AirState(temperature_c=23.0, pressure_pa=99000.0, relative_humidity=0.4, co2_ppm=450.0,
               illuminance_lx=0.0)
# Assumed hand-held instruments: ±0.5 K, ±1 hPa, ±5 %RH taken as σ.
COARSE_SENSORS = EnvironmentSensorParams(temperature_noise_c=0.5, pressure_noise_pa=100.0,
                                         relative_humidity_noise=0.05)
ACCEPTANCE = (0.8, 1.25)
FAR = 5  # the farthest point, shown along the beam
DRAWS = {False: 10_000, True: 1000}
# Edlén (Birch & Downs 1993) closed-form partials of n at 20 °C, 101 325 Pa, 50 %RH (ppm per
# K, hPa, %RH): n − 1 ∝ p / (1 + 0.003661 t) and the water term −f (3.7345 − 0.0401 σ²) 1e-10.
EDLEN_SENSITIVITY_PPM = (-0.93, 0.27, -0.0085)


def cases() -> dict[str, tuple[DistanceModeParams, EnvironmentSensorParams,
                               PointUncertaintyParams]]:
    """Distance mode, weather station and the uncertainties the compensator is told, per case."""
    coarse = PointUncertaintyParams(
        temperature_sigma_c=float(np.hypot(0.5, 0.01 / np.sqrt(12.0))),
        pressure_sigma_pa=float(np.hypot(100.0, 1.0 / np.sqrt(12.0))),
        humidity_sigma=float(np.hypot(0.05, 0.001 / np.sqrt(12.0))))
    return {'ifm': (DistanceModeParams(mode='ifm'), EnvironmentSensorParams(),
                    PointUncertaintyParams(distance_mode='ifm')),
            'adm': (DistanceModeParams(mode='adm'), EnvironmentSensorParams(),
                    PointUncertaintyParams(distance_mode='adm')),
            'coarse_air': (DistanceModeParams(mode='ifm'), COARSE_SENSORS,
                           dataclasses.replace(coarse, distance_mode='ifm'))}


def draw_points(seed: int, case: str, index: int, point_m: np.ndarray, draws: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """``draws`` compensated points (n, 3) of the SMR at ``point_m``, and the covariance the
    compensator gives with the first draw."""
    distance_params, sensor_params, uncertainty = cases()[case]
    name = f'uncertainty.{case}.{index}'
    head_params = TrackerHeadParams()
    distance_m, azimuth_rad, elevation_rad = cartesian_to_spherical(point_m)
    head = TrackerHead(head_params, block_rng(seed, f'{name}.head'),
                       np.array([azimuth_rad, elevation_rad]))
    meter = DistanceMeter(distance_params, block_rng(seed, f'{name}.distance'))
    sensors = EnvironmentSensors(sensor_params, block_rng(seed, f'{name}.environment'))
    # An ADM reads the group path (core.distance_modes): compensated with the group index.
    kind = 'group' if distance_params.mode == 'adm' else 'phase'
    compensator = EnvironmentCompensator(CompensatorParams(index_kind=kind),
                                         uncertainty=uncertainty)
    air = (AIR.temperature_c, AIR.pressure_pa, AIR.relative_humidity, AIR.co2_ppm)
    index_true = float(ciddor_index(HENE_VACUUM_WAVELENGTH_M, *air))
    optical_m = distance_m * index_true / NOMINAL_REFRACTIVE_INDEX
    group_m = distance_m * float(ciddor_group_index(HENE_VACUUM_WAVELENGTH_M, *air)) \
        / NOMINAL_GROUP_INDEX
    out = np.empty((draws, 3))
    covariance = None
    for k in range(draws):
        stamp_s = k * 1e-3
        reading = sensors.measure(AIR)
        for quantity, value in zip(('temperature', 'pressure', 'humidity'), reading[:3],
                                   strict=True):
            compensator.set_reading(quantity, stamp_s, value)
        ifm_m = head.raw_distance_m(distance_m, index_true, NOMINAL_REFRACTIVE_INDEX)
        raw_m = meter.update(stamp_s, True, ifm_m, optical_m, group_m)
        sample = spherical_measurement(head.encoder_angles_rad(), np.zeros(2), raw_m,
                                       head_params.receiver_gain)
        out[k] = compensator.compensate(stamp_s, *sample)
        if covariance is None:
            covariance = compensator.covariance(*sample)
    return out, covariance


def compare(points_m: np.ndarray, truth_m: np.ndarray, covariance: np.ndarray) -> dict[str, Any]:
    """Monte-Carlo against propagated std per tracker axis and per beam axis (radial, h, v)."""
    errors = points_m - truth_m
    _, azimuth_rad, elevation_rad = cartesian_to_spherical(truth_m)
    basis = np.array(beam_basis(azimuth_rad, elevation_rad))  # rows: u, h, v
    mc_xyz, prop_xyz = errors.std(axis=0, ddof=1), np.sqrt(np.diag(covariance))
    mc_beam = (errors @ basis.T).std(axis=0, ddof=1)
    prop_beam = np.sqrt(np.diag(basis @ covariance @ basis.T))
    centred = errors - errors.mean(axis=0)
    mahalanobis2 = np.einsum('ij,jk,ik->i', centred, np.linalg.inv(covariance), centred)
    return {'distance_m': float(np.linalg.norm(truth_m)),
            'mc_std_um': mc_xyz * 1e6, 'propagated_std_um': prop_xyz * 1e6,
            'ratio': mc_xyz / prop_xyz,
            'beam_mc_std_um': mc_beam * 1e6, 'beam_propagated_std_um': prop_beam * 1e6,
            'beam_ratio': mc_beam / prop_beam,
            'mean_error_um': errors.mean(axis=0) * 1e6,
            'mean_mahalanobis2': float(mahalanobis2.mean())}


def index_sensitivity_ppm() -> np.ndarray:
    """``∂n/∂(T, p, RH)`` of the compensator's index model at 20 °C, 101 325 Pa, 50 %RH in ppm
    per K, hPa and %RH, from the gradient of its factor ``f = n0 / n``: ``∂n = −n² ∂f / n0``."""
    params = CompensatorParams()
    nominal = (20.0, 101325.0, 0.5)
    gradient = factor_gradient(lambda t, p, h: index_factor(params, Calibration(), t, p, h)[0],
                               nominal)
    n = index_factor(params, Calibration(), *nominal)[1]
    per_unit = np.array([1.0, 100.0, 0.01])  # K, hPa, %RH
    return -gradient * n ** 2 / params.nominal_refractive_index * 1e6 * per_unit


def _figure(out_dir: Path, results: dict[str, list[dict[str, Any]]],
            radial: dict[str, tuple[np.ndarray, float]]) -> None:
    fig = Figure(figsize=(15, 4.8))
    left, middle, right = fig.subplots(1, 3)
    markers = dict(zip(results, 'osd', strict=False))
    for case, rows in results.items():
        prop = np.concatenate([r['propagated_std_um'] for r in rows])
        mc = np.concatenate([r['mc_std_um'] for r in rows])
        left.loglog(prop, mc, markers[case], label=case, alpha=0.8)
        for axis, colour in zip(range(3), ('C0', 'C1', 'C2'), strict=True):
            middle.plot([r['distance_m'] for r in rows], [r['ratio'][axis] for r in rows],
                        markers[case], color=colour, alpha=0.8,
                        label=f'{case} {"xyz"[axis]}' if case == 'ifm' else None)
    span = np.array(left.get_xlim())
    left.plot(span, span, 'k-', linewidth=0.8)
    for bound in ACCEPTANCE:
        left.plot(span, span * bound, 'k:', linewidth=0.8)
        middle.axhline(bound, color='k', linestyle=':', linewidth=0.8)
    left.xaxis.set_minor_formatter(NullFormatter())
    left.set_xlabel('propagated std [µm]')
    left.set_ylabel('Monte-Carlo std [µm]')
    left.set_title('per tracker axis and point (dotted: 0.8 and 1.25)', fontsize=10)
    left.legend(fontsize=8)
    middle.set_xlabel('distance [m]')
    middle.set_ylabel('Monte-Carlo / propagated std')
    middle.set_title('ratio per tracker axis (o ifm, s adm, d coarse_air)', fontsize=10)
    middle.legend(fontsize=7)
    # Bins of four IFM counts, so that the IFM's rounding does not alias into the histogram.
    width_um = 4e6 * TrackerHeadParams().ifm_resolution_m
    reach_um = max(np.max(np.abs(e)) for e, _ in radial.values())
    edges = width_um * (np.arange(-np.ceil(reach_um / width_um), np.ceil(reach_um / width_um)
                                  + 1.0) + 0.5)
    x = np.linspace(edges[0], edges[-1], 400)
    for case, (errors_um, sigma_um) in radial.items():
        _, _, patches = right.hist(errors_um, bins=edges, density=True, histtype='step',
                                   label=f'{case}: σ {sigma_um:.2f} µm')
        right.plot(x, np.exp(-0.5 * (x / sigma_um) ** 2) / (sigma_um * np.sqrt(2.0 * np.pi)),
                   '--', color=patches[0].get_edgecolor(), linewidth=0.9)
    right.set_xlabel('error along the beam [µm]')
    right.set_ylabel('density')
    right.set_title(f'along the beam at {results["ifm"][FAR]["distance_m"]:.1f} m '
                    '(dashed: propagated)', fontsize=10)
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / 'uncertainty.png', dpi=110)


@experiment('uncertainty', 'Beyond the paper: the per-point covariance of /tracker/point_cov '
            'against the spread of seeded Monte-Carlo draws of the head, weather station and '
            'compensator')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    draws = DRAWS[quick]
    results: dict[str, list[dict[str, Any]]] = {}
    radial = {}
    for case in cases():
        results[case] = []
        for index, truth in enumerate(POINTS):
            points, covariance = draw_points(seed, case, index, truth, draws)
            results[case].append(compare(points, truth, covariance))
            if index == FAR:
                beam = beam_basis(*cartesian_to_spherical(truth)[1:])[0]
                radial[case] = ((points - truth) @ beam * 1e6,
                                results[case][-1]['beam_propagated_std_um'][0])
    _figure(out_dir, results, radial)
    ratios = np.array([r[key] for rows in results.values() for r in rows
                       for key in ('ratio', 'beam_ratio')])
    low, high = float(ratios.min()), float(ratios.max())
    accepted = bool(ACCEPTANCE[0] <= low and high <= ACCEPTANCE[1])
    sensitivity = index_sensitivity_ppm()
    sensitivity_agrees = bool(np.allclose(sensitivity, EDLEN_SENSITIVITY_PPM, rtol=0.05))
    numbers = {'draws_per_point': draws, 'points_m': POINTS, 'cases': results,
               'ratio_range': [low, high], 'accepted': accepted,
               'acceptance': list(ACCEPTANCE),
               'index_sensitivity_ppm_per_k_hpa_percent_rh': sensitivity}
    comparisons = [
        PaperComparison(
            'not in the paper (uncertainty)', 'MC / propagated std, every axis, point and case',
            f'within {ACCEPTANCE[0]}–{ACCEPTANCE[1]}; tracker noise of docs/DESIGN.md (API T3: '
            'σ_range 1.2 µm, σ_az 0.49″, σ_el 0.69″)', f'{low:.3f}–{high:.3f} over '
            f'{ratios.size} axes (x, y, z and beam), {draws} draws each',
            'agrees' if accepted else 'differs: the propagation misses a noise term'),
        PaperComparison(
            'not in the paper (uncertainty)', 'air-index sensitivity to T, p, RH (Ciddor, numeric)',
            'Edlén closed form −0.93 ppm/K, +0.27 ppm/hPa, −0.0085 ppm/%RH',
            ', '.join(f'{v:+.4g}' for v in sensitivity) + ' ppm per K, hPa, %RH',
            'agrees' if sensitivity_agrees else 'differs: beyond 5 %')]
    return ExperimentResult(numbers=numbers, comparisons=comparisons)
