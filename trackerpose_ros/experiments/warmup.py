"""Warm-up drift and the drift check (issue 12): fixed reference SMRs re-measured while warming up.

The tracker is powered on at τ = 0 and warms up for two hours (``status.warm_up_s`` = 7200 s, the
warm-up time found for a Leica AT960-MR; ``core.warmup``), its distance and angle zeros drifting
by the example figures of :data:`WARMUP` (a few tenths of a millimetre at the references). Four
reference SMRs sit in fixed nests on the hall's floor and walls, 3–6 m from the tracker. Every
check interval the tracker turns to each nest in turn (:data:`MOVE_S` apart), lets the ADM
acquire, and averages its good samples for the dwell time: the offline rig's own devices (the
nodes' blocks, ``Rig(params, scenario=NestScenario(...))``), driven at the check instants only,
so two hours of rig time take seconds. The readings at power-on are the references' nominal
values.

The drift check fits the head's zero drifts (distance, azimuth, elevation: the model of
``core.warmup``) to the references' spherical differences by least squares (the mean over the
references) and subtracts them. Two residuals, both out of sample:

- **held**: the correction of the previous check applied to the next epoch's readings (what a
  user measuring between checks gets);
- **leave-one-out**: the correction fitted to three references applied to the fourth.

``--quick`` checks every 40 min with 50 ms dwells. There is no paper figure to compare with.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.calibration.nest_scenario import NestScenario
from trackerpose_ros.config import apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.spherical import spherical_to_cartesian
from trackerpose_ros.core.tracker_head import wrap_angle_rad
from trackerpose_ros.core.tracker_status import TrackerState
from trackerpose_ros.core.warmup import WarmupParams, warmup_drift
from trackerpose_ros.experiments.registry import ExperimentResult, PaperComparison, experiment
from trackerpose_ros.sim.rig import Rig, rig_params

# Reference nests in ``tracker`` [m]: floor and wall points 3–6.5 m away, spread in azimuth and
# elevation so that the drift check sees every zero from several directions.
REFERENCES_M = np.array([[3.0, 1.0, -0.5], [-1.5, 4.0, 0.2], [5.5, -3.0, 1.0],
                         [2.0, -6.0, -0.8]])
# Example warm-up drift: τ = 30 min and in all a few tenths of a millimetre at the references
# (Pollack Periodica 15(3), 2020: up to tenths of a millimetre, about two hours; core.warmup).
WARMUP = WarmupParams(time_constant_s=1800.0, distance_drift_m=30e-6, azimuth_drift_rad=15e-6,
                      elevation_drift_rad=-20e-6)
WARM_UP_S = 7200.0
# (check interval, dwell per reference) [s], full and quick.
SCHEDULE = {False: (600.0, 0.5), True: (2400.0, 0.05)}
# Time to turn to the next nest [s], and what is discarded after it (ADM acquisition + margin).
MOVE_S = 10.0
SETTLE_S = 0.1
REFLECTOR = 'rrr_1.5in'


def warmup_rig(seed: int) -> tuple[Rig, NestScenario]:
    """The offline rig (ideal pointing) with the example warm-up, the SMR in the first nest."""
    config = apply_set(load_rig_config(default_config_path()), [
        f'all.seed={seed}', 'tracker_head.pointing_mode=ideal', f'all.errors.reflector={REFLECTOR}',
        f'tracker_head.status.warm_up_s={WARM_UP_S}',
        f'tracker_head.warmup.time_constant_s={WARMUP.time_constant_s}',
        f'tracker_head.warmup.distance_drift_m={WARMUP.distance_drift_m}',
        f'tracker_head.warmup.azimuth_drift_rad={WARMUP.azimuth_drift_rad}',
        f'tracker_head.warmup.elevation_drift_rad={WARMUP.elevation_drift_rad}'])
    params = rig_params(config)
    scenario = NestScenario(params.scenario, REFERENCES_M[0])
    return Rig(params, scenario=scenario), scenario


class Session:
    """Drives the rig's tracker, PSD and centroid blocks at chosen scenario times."""

    def __init__(self, rig: Rig, scenario: NestScenario) -> None:
        self.rig = rig
        self.scenario = scenario
        self.rate_hz = rig.params.scenario.timing.trigger_rate_hz
        self.last_tau_s = 0.0

    def measure(self, nest_m: np.ndarray, start_s: float, dwell_s: float
                ) -> tuple[np.ndarray, TrackerState]:
        """Mean ``(distance, azimuth, elevation)`` of the good samples of a dwell at ``nest_m``
        starting at ``start_s``, and the tracker state during it."""
        self.scenario.move(nest_m)
        rig, samples, state = self.rig, [], TrackerState.NOT_READY
        settle = round(SETTLE_S * self.rate_hz)
        for i in range(settle + round(dwell_s * self.rate_hz)):
            tau_s = start_s + i / self.rate_hz
            head = rig.tracker.trigger(tau_s, tau_s - self.last_tau_s, np.zeros(2))
            self.last_tau_s = tau_s
            block, _ = rig.psd.block(tau_s, head.true_angles_rad)
            x_m, y_m, _ = rig.centroid.process(block)
            reading = rig.tracker.read(head, np.array([x_m, y_m]))
            if i >= settle and reading.ok:
                samples.append(reading.spherical)
                state = reading.state
        if not samples:
            raise RuntimeError(f'no good sample at nest {list(nest_m)} from τ = {start_s} s')
        return np.mean(samples, axis=0), state


def spherical_difference(measured: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """``measured − nominal`` (..., 3) with the azimuth difference wrapped."""
    delta = measured - nominal
    delta[..., 1] = wrap_angle_rad(delta[..., 1])
    return delta


def position_error_m(spherical: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """Distance [m] between the points of two arrays of spherical readings (..., 3)."""
    flat_a, flat_b = spherical.reshape(-1, 3), nominal.reshape(-1, 3)
    error = [np.linalg.norm(spherical_to_cartesian(*a) - spherical_to_cartesian(*b))
             for a, b in zip(flat_a, flat_b, strict=True)]
    return np.array(error).reshape(spherical.shape[:-1])


def drift_check(readings: np.ndarray) -> dict[str, np.ndarray]:
    """Errors before and after the drift check, from ``readings`` (epoch, reference, 3).

    Returns per (epoch, reference) the uncorrected, held and leave-one-out position errors [m]
    (held is NaN at the first epoch) and the fitted zero drifts per epoch (epoch, 3).
    """
    nominal = readings[0]
    delta = spherical_difference(readings, nominal)
    fitted = delta.mean(axis=1)
    n_epochs, n_refs, _ = readings.shape
    held = np.full((n_epochs, n_refs), np.nan)
    held[1:] = position_error_m(readings[1:] - fitted[:-1, None, :],
                                np.broadcast_to(nominal, readings[1:].shape))
    others = (delta.sum(axis=1, keepdims=True) - delta) / (n_refs - 1)
    return {'uncorrected_m': position_error_m(readings, np.broadcast_to(nominal, readings.shape)),
            'held_m': held,
            'leave_one_out_m': position_error_m(readings - others,
                                                np.broadcast_to(nominal, readings.shape)),
            'fitted': fitted}


def run_session(seed: int, quick: bool) -> dict[str, Any]:
    interval_s, dwell_s = SCHEDULE[quick]
    rig, scenario = warmup_rig(seed)
    session = Session(rig, scenario)
    epochs_s = np.arange(0.0, WARM_UP_S + 0.5 * interval_s, interval_s)
    readings = np.empty((epochs_s.size, len(REFERENCES_M), 3))
    states = []
    for e, epoch_s in enumerate(epochs_s):
        for i, nest_m in enumerate(REFERENCES_M):
            readings[e, i], state = session.measure(nest_m, epoch_s + i * MOVE_S, dwell_s)
        states.append(state)
    return {'epochs_s': epochs_s, 'readings': readings, 'states': states,
            **drift_check(readings)}


def rms_um(values_m: np.ndarray) -> float:
    finite = values_m[np.isfinite(values_m)]
    return float(np.sqrt(np.mean(finite ** 2)) * 1e6)


def summarise(result: dict[str, Any]) -> dict[str, Any]:
    epochs_s = result['epochs_s']
    model = np.array([[d, *a] for d, a in (warmup_drift(WARMUP, t) for t in epochs_s)])
    later = slice(1, None)  # epoch 0 defines the nominal values
    fit_error = result['fitted'] - model
    return {
        'epochs_s': epochs_s.tolist(),
        'references_m': REFERENCES_M.tolist(),
        'reflector': REFLECTOR,
        'warmup': {'time_constant_s': WARMUP.time_constant_s,
                   'distance_drift_um': WARMUP.distance_drift_m * 1e6,
                   'azimuth_drift_urad': WARMUP.azimuth_drift_rad * 1e6,
                   'elevation_drift_urad': WARMUP.elevation_drift_rad * 1e6,
                   'warm_up_s': WARM_UP_S},
        'states': [s.name for s in result['states']],
        'uncorrected_max_um': float(np.max(result['uncorrected_m'][later]) * 1e6),
        'uncorrected_rms_um': rms_um(result['uncorrected_m'][later]),
        'uncorrected_final_um': (result['uncorrected_m'][-1] * 1e6).tolist(),
        'held_rms_um': rms_um(result['held_m'][later]),
        'held_max_um': float(np.nanmax(result['held_m'][later]) * 1e6),
        'leave_one_out_rms_um': rms_um(result['leave_one_out_m'][later]),
        'leave_one_out_max_um': float(np.max(result['leave_one_out_m'][later]) * 1e6),
        'fitted_distance_um': (result['fitted'][:, 0] * 1e6).tolist(),
        'fitted_azimuth_urad': (result['fitted'][:, 1] * 1e6).tolist(),
        'fitted_elevation_urad': (result['fitted'][:, 2] * 1e6).tolist(),
        'fit_minus_model_max': {'distance_um': float(np.max(np.abs(fit_error[:, 0])) * 1e6),
                                'azimuth_urad': float(np.max(np.abs(fit_error[:, 1])) * 1e6),
                                'elevation_urad': float(np.max(np.abs(fit_error[:, 2])) * 1e6)},
    }


def _figure(out_dir: Path, result: dict[str, Any]) -> None:
    minutes = result['epochs_s'] / 60.0
    fig = Figure(figsize=(13, 4.2))
    drift_ax, fit_ax, residual_ax = fig.subplots(1, 3)
    for i, error in enumerate(result['uncorrected_m'].T):
        drift_ax.plot(minutes, error * 1e6, 'o-', markersize=3,
                      label=f'ref {i + 1} ({np.linalg.norm(REFERENCES_M[i]):.1f} m)')
    drift_ax.set_title('drift of each reference from power-on', fontsize=10)
    drift_ax.set_ylabel('position change [µm]')
    fine = np.linspace(0.0, result['epochs_s'][-1], 200)
    model = np.array([[d, *a] for d, a in (warmup_drift(WARMUP, t) for t in fine)]) * 1e6
    for k, (label, colour) in enumerate((('distance [µm]', 'C0'), ('azimuth [µrad]', 'C1'),
                                         ('elevation [µrad]', 'C2'))):
        fit_ax.plot(fine / 60.0, model[:, k], color=colour, linewidth=0.8)
        fit_ax.plot(minutes, result['fitted'][:, k] * 1e6, 'o', color=colour, markersize=3,
                    label=label)
    fit_ax.set_title('zero drifts fitted at each check (line: model)', fontsize=10)
    residual_ax.semilogy(minutes[1:], np.sqrt(np.mean(result['uncorrected_m'][1:] ** 2, 1)) * 1e6,
                         'o-', label='uncorrected')
    residual_ax.semilogy(minutes[1:], np.sqrt(np.mean(result['held_m'][1:] ** 2, 1)) * 1e6,
                         's-', label='previous check held')
    residual_ax.semilogy(minutes[1:],
                         np.sqrt(np.mean(result['leave_one_out_m'][1:] ** 2, 1)) * 1e6,
                         '^-', label='leave one out')
    residual_ax.set_title('RMS position error over the references', fontsize=10)
    residual_ax.set_ylabel('[µm]')
    for ax in (drift_ax, fit_ax, residual_ax):
        ax.axvspan(0.0, WARM_UP_S / 60.0, color='0.92', label='_warming up')
        ax.set_xlabel('time since power-on [min]')
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / 'warmup.png', dpi=110)


@experiment('warmup', 'Beyond the paper: warm-up drift of the head over 2 h and a drift check '
            'on four fixed reference SMRs')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    result = run_session(seed, quick)
    _figure(out_dir, result)
    n = summarise(result)
    item = 'not in the paper (warm-up)'
    comparisons = [
        PaperComparison(item, 'reference drift during a 2 h warm-up', '—',
                        f'max {n["uncorrected_max_um"]:.0f} µm, RMS '
                        f'{n["uncorrected_rms_um"]:.0f} µm (τ = '
                        f'{WARMUP.time_constant_s / 60:.0f} min)',
                        'no paper figure; tenths of a millimetre over ~2 h as reported for the '
                        'AT960-MR (Pollack Periodica 15(3), 2020)'),
        PaperComparison(item, 'error after the drift check', '—',
                        f'held RMS {n["held_rms_um"]:.1f} µm, leave-one-out RMS '
                        f'{n["leave_one_out_rms_um"]:.1f} µm',
                        'no paper figure; the check '
                        + ('reduces' if n['held_rms_um'] < n['uncorrected_rms_um']
                           and n['leave_one_out_rms_um'] < n['uncorrected_rms_um']
                           else 'does not reduce')
                        + ' the error'),
    ]
    return ExperimentResult(numbers=n, comparisons=comparisons)
