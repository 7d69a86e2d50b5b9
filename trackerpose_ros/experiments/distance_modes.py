"""Distance modes after a beam break (issue 12): the ``beam_break`` scenario in each mode.

The offline rig (ideal pointing, ``config/rig.yaml`` + ``config/scenarios/beam_break.yaml``) runs
with the beam blocked from τ = 5.0 s to 5.5 s, once per distance mode (``core.distance_modes``).
The IFM-only tracker is homed by the operator, who starts the procedure ``HOMING_DELAY_S`` after
the beam is back. Per mode: how long each status lasts, when the first good sample comes (the
recovery time after the beam returns), and the distance error (reading minus the true optical
distance ``L·n/n0``) before the break and after the recovery: its mean (an IFM set by the ADM
keeps the ADM's error as an offset) and spread (the ADM alone is noisier).

``--quick`` blocks the beam from τ = 0.5 s to 1.0 s and homes in 0.5 s, for smoke tests.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.distance_modes import DISTANCE_MODES, adm_sigma_m
from trackerpose_ros.core.refractive_index import ciddor_index
from trackerpose_ros.core.tracker_status import SampleStatus
from trackerpose_ros.experiments.registry import ExperimentResult, experiment
from trackerpose_ros.sim.rig import Recording, Rig, rig_params

# Assumed: the operator notices the lost distance and starts homing half a second later.
HOMING_DELAY_S = 0.5
# (beam blocked from, to, homing time, run on after the recovery) [s]: the scenario's, and the
# quick ones.
WINDOWS = {False: (5.0, 5.5, 10.0, 1.0), True: (0.5, 1.0, 0.5, 0.3)}
# Window of the distance-error statistics before the break and after the recovery [s].
STATISTICS_S = 0.5


def mode_rig(seed: int, mode: str, quick: bool) -> Rig:
    """The offline rig of the beam_break scenario in distance ``mode``."""
    start_s, end_s, homing_s, _ = WINDOWS[quick]
    config = apply_scenario(load_rig_config(default_config_path()), 'beam_break')
    config = apply_set(config, ['tracker_head.pointing_mode=ideal', f'all.seed={seed}',
                                f'all.occlusion.windows_s=[{start_s}, {end_s}]',
                                f'tracker_head.distance.mode={mode}',
                                f'tracker_head.distance.homing_time_s={homing_s}'])
    return Rig(rig_params(config))


def run_mode(seed: int, mode: str, quick: bool) -> tuple[Rig, Recording]:
    """Run one mode a while past its expected recovery; home the IFM-only tracker."""
    _, end_s, homing_s, after_s = WINDOWS[quick]
    rig = mode_rig(seed, mode, quick)
    acquisition_s = rig.params.distance.adm_acquisition_time_s
    home_at_s = end_s + HOMING_DELAY_S
    done_s = (home_at_s + homing_s if mode == 'ifm' else end_s + acquisition_s) + after_s
    recording = Recording()
    rig.run(home_at_s, recording=recording)
    if mode == 'ifm':
        rig.tracker.request_homing(rig.clock.scenario_time_s(rig.k - 1))
    rig.run(done_s - home_at_s, recording=recording)
    return rig, recording


def distance_errors_m(rig: Rig, recording: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Scenario times and errors of the good samples' distances against ``|p|·n/n0``."""
    scenario, head = rig.scenario, rig.params.head
    n0 = rig.params.mode.nominal_refractive_index
    tau = recording.stamps('/tracker/spherical') - rig.params.scenario.timing.start_time_s
    truth = []
    for t in tau:
        air = scenario.air(float(t))
        index = float(ciddor_index(head.wavelength_vac_m, air.temperature_c, air.pressure_pa,
                                   air.relative_humidity, air.co2_ppm))
        truth.append(np.linalg.norm(scenario.instrument_target_m(float(t))) * index / n0)
    return tau, recording.values('/tracker/spherical')[:, 0] - np.array(truth)


def durations_s(tau: np.ndarray, status: np.ndarray, after_s: float) -> dict[str, float]:
    """Time each status is reported after ``after_s`` (one trigger period per sample)."""
    period_s = float(np.median(np.diff(tau)))
    later = tau >= after_s - 0.5 * period_s
    return {s.name: round(float(np.sum(status[later] == s)) * period_s, 6) for s in SampleStatus
            if np.any(status[later] == s)}


def summarise(rig: Rig, recording: Recording, quick: bool) -> dict[str, Any]:
    start_s, end_s, _, _ = WINDOWS[quick]
    offset_s = rig.params.scenario.timing.start_time_s
    tau_status = recording.stamps('/tracker/status') - offset_s
    status = recording.values('/tracker/status')[:, 0]
    tau, error = distance_errors_m(rig, recording)
    recovered = tau[tau >= end_s]
    recovery_s = float(recovered[0] - end_s) if recovered.size else float('nan')
    before = error[(tau >= start_s - STATISTICS_S) & (tau < start_s)]
    after = error[(tau >= end_s + recovery_s) & (tau < end_s + recovery_s + STATISTICS_S)]
    distance_m = float(np.linalg.norm(rig.scenario.instrument_target_m(end_s)))
    return {
        'recovery_s': recovery_s,
        'good_samples_while_blocked': int(np.sum((tau >= start_s) & (tau < end_s))),
        'status_durations_s': durations_s(tau_status, status, start_s),
        'error_before_mean_um': float(np.mean(before) * 1e6),
        'error_before_std_um': float(np.std(before) * 1e6),
        'error_after_mean_um': float(np.mean(after) * 1e6),
        'error_after_std_um': float(np.std(after) * 1e6),
        'adm_sigma_um': adm_sigma_m(rig.params.distance, distance_m) * 1e6,
        'series': (tau, error, tau_status, status),
    }


def _figure(out_dir: Path, results: dict[str, dict[str, Any]], quick: bool) -> None:
    start_s, end_s, _, _ = WINDOWS[quick]
    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(len(results), 2, squeeze=False)
    for row, (mode, numbers) in enumerate(results.items()):
        tau, error, tau_status, status = numbers['series']
        left, right = axes[row]
        left.plot(tau, error * 1e6, '.', markersize=1.5)
        right.step(tau_status, status, where='post')
        for ax in (left, right):
            ax.axvspan(start_s, end_s, color='0.85', label='beam blocked')
            if mode == 'ifm':
                ax.axvline(end_s + HOMING_DELAY_S, color='k', linestyle='--', linewidth=0.8,
                           label='homing requested')
            ax.set_xlim(start_s - STATISTICS_S, tau_status[-1])
        left.legend(loc='upper right', fontsize=7)
        left.set_ylabel('distance error [µm]')
        left.set_title(f'{mode}: first good sample {numbers["recovery_s"] * 1e3:.0f} ms after '
                       f'the beam returns', fontsize=10)
        right.set_yticks([s.value for s in SampleStatus])
        right.set_yticklabels([s.name for s in SampleStatus], fontsize=7)
        right.set_title(f'{mode}: sample status', fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel('scenario time τ [s]')
    fig.tight_layout()
    fig.savefig(out_dir / 'distance_modes.png', dpi=110)


@experiment('distance_modes', 'Beyond the paper: recovery of the IFM, ADM and IFM-set-by-ADM '
            'distance modes after the beam is blocked for 0.5 s')
def run(out_dir: Path, seed: int, quick: bool) -> ExperimentResult:
    results = {}
    for mode in DISTANCE_MODES:
        results[mode] = summarise(*run_mode(seed, mode, quick), quick)
    _figure(out_dir, results, quick)
    numbers = {mode: {k: v for k, v in r.items() if k != 'series'} for mode, r in results.items()}
    numbers['homing_delay_s'] = HOMING_DELAY_S
    return ExperimentResult(numbers=numbers)
